; Three parts into the caddy, then back at the caddy station: screw2, the large gear and the
; gearbox bottom. The robot starts at the caddy station, hand empty.
(define (problem fetch-three)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (and (in screw2 caddy) (in largegear caddy) (in gearboxbottom caddy)
              (at robot caddy))))
