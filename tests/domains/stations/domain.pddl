; Drives to stations of one type (and a dock of another), written to test partial pooling
; (docs/reference/semantics.md, "Partial pooling"): the same action on many ground arguments, a few
; observations each, and two failure modes.
(define (domain stations)
  (:requirements :strips :typing)
  (:types robot station dock)
  (:predicates
    (ready ?r - robot)
    (at ?r - robot ?s - station)
    (docked ?r - robot ?d - dock))
  (:action drive
    :parameters (?r - robot ?s - station)
    :precondition (ready ?r)
    :effect (at ?r ?s))
  (:action dock
    :parameters (?r - robot ?d - dock)
    :precondition (ready ?r)
    :effect (docked ?r ?d)))
