; Assemble a kit: every part into the caddy, then the caddy onto the inspection station.
(define (problem assemble)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (and (in screw1 caddy) (in screw2 caddy) (in smallgear caddy) (in largegear caddy)
              (in gearboxtop caddy) (in gearboxbottom caddy) (on caddy inspection))))
