"""The experience and its stores: observations, the statistics learned from them, the SQLite and
PostgreSQL stores and the import formats."""
