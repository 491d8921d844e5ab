; Nothing moves the robot to a place the problem does not connect: b is unreachable when
; the robot is nowhere.
(define (problem stranded)
  (:domain routes)
  (:objects bot - robot a b - place)
  (:init)
  (:goal (at bot b)))
