; Fetch the screw1 into the caddy and return to the caddy station. The robot starts as in the
; paper's protocol: at the caddy station, hand empty.
(define (problem fetch-screw1)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (and (in screw1 caddy) (at robot caddy))))
