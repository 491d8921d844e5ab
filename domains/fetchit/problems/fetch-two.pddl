; Two parts into the caddy, then back at the caddy station: screw1, then the small gear. The
; robot starts as in the paper's protocol: at the caddy station, hand empty.
(define (problem fetch-two)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (and (in screw1 caddy) (in smallgear caddy) (at robot caddy))))
