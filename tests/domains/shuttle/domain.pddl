; The caddy example of the paper's section III-D, as a domain that is not FetchIt!: pick up
; a caddy, move to the assembly location, put it down on the desk.
(define (domain shuttle)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions)
  (:types robot thing place)
  (:constants desk - place)
  (:predicates
    (hand-empty ?r - robot)
    (reachable ?r - robot ?x - thing)
    (holding ?r - robot ?x - thing)
    (arm-up ?r - robot)
    (at ?r - robot ?p - place)
    (near-desk ?r - robot)
    (on ?x - thing ?p - place)
    (looked ?r - robot))
  (:action pick-up
    :parameters (?r - robot ?x - thing)
    :precondition (and (hand-empty ?r) (reachable ?r ?x))
    :effect (and (holding ?r ?x) (not (hand-empty ?r)) (arm-up ?r)))
  (:action move-to
    :parameters (?r - robot ?p - place)
    :precondition (or (not (at ?r ?p)) (not (near-desk ?r)))
    :effect (and (at ?r ?p) (near-desk ?r)))
  (:action put-down
    :parameters (?r - robot ?x - thing ?p - place)
    :precondition (and (holding ?r ?x) (near-desk ?r))
    :effect (and (on ?x ?p) (not (holding ?r ?x)) (hand-empty ?r) (not (arm-up ?r))))
  (:action look
    :parameters (?r - robot ?x - thing)
    :precondition (imply (holding ?r ?x) (arm-up ?r))
    :effect (looked ?r)))
