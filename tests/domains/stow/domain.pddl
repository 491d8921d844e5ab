; A kit of one part, written to pin down failure locations (docs/reference/semantics.md): a box to
; open, a part to grasp (retried in a GOTO loop) and stow in the box, a bench to tidy. A
; grasp can miss (the part stays within reach) or knock the part off the table (out of
; reach, so the next attempt cannot start).
(define (domain stow)
  (:requirements :strips :typing)
  (:types robot item container)
  (:predicates
    (hand-empty ?r - robot)
    (reachable ?o - item)
    (holding ?r - robot ?o - item)
    (open ?b - container)
    (in ?o - item ?b - container)
    (tidied ?r - robot))
  (:action open-box
    :parameters (?r - robot ?b - container)
    :precondition (hand-empty ?r)
    :effect (open ?b))
  (:action grasp
    :parameters (?r - robot ?o - item)
    :precondition (and (hand-empty ?r) (reachable ?o))
    :effect (and (holding ?r ?o) (not (hand-empty ?r))))
  (:action stow
    :parameters (?r - robot ?o - item ?b - container)
    :precondition (and (holding ?r ?o) (open ?b))
    :effect (and (in ?o ?b) (not (holding ?r ?o)) (hand-empty ?r)))
  (:action tidy
    :parameters (?r - robot)
    :precondition (hand-empty ?r)
    :effect (tidied ?r)))
