"""The FetchIt! kit: the parts one assembly gathers into the caddy (docs/guides/arena.md)."""

KIT = ("screw1", "screw2", "smallgear", "largegear", "gearboxtop", "gearboxbottom")
