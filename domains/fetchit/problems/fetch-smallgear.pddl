; Fetch the smallgear into the caddy and return to the caddy station. The robot starts as in the
; paper's protocol: at the caddy station, hand empty.
(define (problem fetch-smallgear)
  (:domain fetchit)
  (:objects robot - agent caddy - container)
  (:init (at robot caddy) (hand-empty robot))
  (:goal (and (in smallgear caddy) (at robot caddy))))
