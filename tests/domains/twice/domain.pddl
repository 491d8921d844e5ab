(define (domain twice)
  (:requirements :strips)
  (:predicates (a ?x) (b ?x) (done ?x))
  (:action act
    :parameters (?x)
    :precondition (and (a ?x) (b ?x))
    :effect (done ?x)))
