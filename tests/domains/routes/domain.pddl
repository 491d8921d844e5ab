; Two routes of known reliability and speed: the ranking's right answer is known exactly.
(define (domain routes)
  (:requirements :strips :typing)
  (:types robot place)
  (:predicates (at ?r - robot ?p - place))
  (:action go-safe
    :parameters (?r - robot ?from - place ?to - place)
    :precondition (at ?r ?from)
    :effect (and (at ?r ?to) (not (at ?r ?from))))
  (:action go-risky
    :parameters (?r - robot ?from - place ?to - place)
    :precondition (at ?r ?from)
    :effect (and (at ?r ?to) (not (at ?r ?from)))))
