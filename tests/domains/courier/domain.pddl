; A test domain for the learned model (tests/test_learning.py): haul has two success groups
; with two failure modes each and a pre-condition of two disjuncts that can both hold; scan
; has the one default group and no prior.
(define (domain courier)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions)
  (:types robot parcel place)
  (:predicates
    (at ?r - robot ?p - place)
    (holding ?r - robot ?x - parcel)
    (charged ?r - robot)
    (mapped ?p - place)
    (dropped ?x - parcel)
    (taken ?x - parcel)
    (scanned ?x - parcel)
    (blurred ?x - parcel))
  (:action haul
    :parameters (?r - robot ?x - parcel ?from - place ?to - place)
    :precondition (and (at ?r ?from) (holding ?r ?x) (or (charged ?r) (mapped ?to)))
    :effect (and (at ?r ?to) (not (at ?r ?from)) (holding ?r ?x)))
  (:action scan
    :parameters (?r - robot ?x - parcel)
    :precondition (holding ?r ?x)
    :effect (scanned ?x)))
