; The FetchIt! mobile manipulation challenge (ICRA 2019) as a PDDL domain.
;
; Locations follow the paper's Table I: the robot is `at` a part when it stands at the
; station that part is picked from, `at` the caddy when it stands at the caddy (kit) station,
; and `at` the inspection station after delivering. Operating conditions, success groups,
; failure modes, priors and the fetch / assemble scripts are in domain.assess beside this
; file; this file stays plain PDDL that any planner reads.
(define (domain fetchit)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions)
  (:types
    agent location - object
    part container station - location
    screw gear gearbox - part)
  (:constants
    screw1 screw2 - screw
    smallgear largegear - gear
    gearboxtop gearboxbottom - gearbox
    inspection - station)
  (:predicates
    (at ?a - agent ?l - location)
    (see ?a - agent ?p - part)
    (gripper-open ?a - agent)
    (hand-empty ?a - agent)
    (grasping ?a - agent ?p - part)
    (grasp-from-top ?a - agent ?p - part)
    (holding ?a - agent ?p - part)
    (in ?p - part ?c - container)
    (on ?c - container ?s - station)
    (caddy-loaded ?a - agent ?c - container)
    (dropped ?p - part)
    (knocked-over ?p - part)
    ; a part that was in the container when the last action began is not any more (that
    ; action knocked it out, or it fell out on the way)
    (spilled ?c - container))

  ; find(agent, object): perceive the part at the station the robot stands at.
  (:action find
    :parameters (?a - agent ?p - part)
    :precondition (and (at ?a ?p) (not (holding ?a ?p)))
    :effect (see ?a ?p))

  (:action openGripper
    :parameters (?a - agent)
    :precondition (hand-empty ?a)
    :effect (gripper-open ?a))

  (:action closeGripper
    :parameters (?a - agent)
    :precondition (gripper-open ?a)
    :effect (not (gripper-open ?a)))

  ; grasp(agent, object): reach the perceived part from the side and close the fingers on it.
  (:action grasp
    :parameters (?a - agent ?p - part)
    :precondition (and (at ?a ?p) (see ?a ?p) (hand-empty ?a) (gripper-open ?a))
    :effect (and (grasping ?a ?p) (not (hand-empty ?a)) (not (gripper-open ?a))))

  ; The other grasp strategy: from above, which takes a slower arm configuration.
  (:action grasp-top
    :parameters (?a - agent ?p - part)
    :precondition (and (at ?a ?p) (see ?a ?p) (hand-empty ?a) (gripper-open ?a))
    :effect (and (grasping ?a ?p) (grasp-from-top ?a ?p) (not (hand-empty ?a))
                 (not (gripper-open ?a))))

  ; pickup(agent, object): lift the part. Three alternative pre-conditions: the part is held in
  ; a side grasp, in a top grasp, or pickup grasps it itself (reach, close, lift in one motion).
  (:action pickup
    :parameters (?a - agent ?p - part)
    :precondition (or (and (grasping ?a ?p) (not (grasp-from-top ?a ?p)))
                      (and (grasping ?a ?p) (grasp-from-top ?a ?p))
                      (and (at ?a ?p) (see ?a ?p) (hand-empty ?a) (gripper-open ?a)))
    :effect (and (holding ?a ?p) (grasping ?a ?p) (not (hand-empty ?a))
                 (not (gripper-open ?a))))

  (:action release
    :parameters (?a - agent ?p - part)
    :precondition (or (grasping ?a ?p) (holding ?a ?p))
    :effect (and (not (grasping ?a ?p)) (not (holding ?a ?p)) (not (grasp-from-top ?a ?p))
                 (hand-empty ?a) (gripper-open ?a)))

  ; goTo(agent, location1, location2): drive from location2 to location1, hand empty, by the
  ; short route through the narrow middle of the floor.
  (:action goTo
    :parameters (?a - agent ?to - location ?from - location)
    :precondition (and (at ?a ?from) (hand-empty ?a))
    :effect (and (at ?a ?to) (not (at ?a ?from))))

  ; The long route, along the tables: farther, with more room.
  (:action goTo-perimeter
    :parameters (?a - agent ?to - location ?from - location)
    :precondition (and (at ?a ?from) (hand-empty ?a))
    :effect (and (at ?a ?to) (not (at ?a ?from))))

  ; carry(agent, object, location): drive from the part's station to a location holding it,
  ; by the short route.
  ; carry and place: two alternative pre-conditions, the part held in a side grasp or in a
  ; top grasp. The robot acts differently in each (a part held from the top hangs lower and
  ; is let go of from above), so it learns each from its own experience.
  (:action carry
    :parameters (?a - agent ?p - part ?l - location)
    :precondition (or (and (holding ?a ?p) (at ?a ?p) (not (grasp-from-top ?a ?p)))
                      (and (holding ?a ?p) (at ?a ?p) (grasp-from-top ?a ?p)))
    :effect (and (at ?a ?l) (not (at ?a ?p)) (holding ?a ?p)))

  (:action carry-perimeter
    :parameters (?a - agent ?p - part ?l - location)
    :precondition (and (holding ?a ?p) (at ?a ?p))
    :effect (and (at ?a ?l) (not (at ?a ?p)) (holding ?a ?p)))

  ; place(agent, object, caddy): put the held part into its caddy compartment. Four
  ; pre-conditions: the part held in a side or a top grasp, and of each the case where the
  ; caddy holds no part yet. A part lowered beside others meets their tops and the fingers'
  ; room is theirs too, so the robot learns the empty caddy apart: a place into an empty
  ; caddy holds two disjuncts (the grasp's, and the grasp's with the caddy empty), into an
  ; occupied one the grasp's alone. The parts already in the caddy stay in it (not spilled):
  ; one that the part lowered, or the hand, knocks out is this place's failure.
  (:action place
    :parameters (?a - agent ?p - part ?c - container)
    :precondition (or (and (holding ?a ?p) (at ?a ?c) (not (caddy-loaded ?a ?c))
                           (not (grasp-from-top ?a ?p)))
                      (and (holding ?a ?p) (at ?a ?c) (not (caddy-loaded ?a ?c))
                           (grasp-from-top ?a ?p))
                      (and (holding ?a ?p) (at ?a ?c) (not (caddy-loaded ?a ?c))
                           (not (grasp-from-top ?a ?p))
                           (not (in screw1 ?c)) (not (in screw2 ?c)) (not (in smallgear ?c))
                           (not (in largegear ?c)) (not (in gearboxtop ?c))
                           (not (in gearboxbottom ?c)))
                      (and (holding ?a ?p) (at ?a ?c) (not (caddy-loaded ?a ?c))
                           (grasp-from-top ?a ?p)
                           (not (in screw1 ?c)) (not (in screw2 ?c)) (not (in smallgear ?c))
                           (not (in largegear ?c)) (not (in gearboxtop ?c))
                           (not (in gearboxbottom ?c))))
    :effect (and (in ?p ?c) (not (holding ?a ?p)) (not (grasping ?a ?p))
                 (not (grasp-from-top ?a ?p)) (hand-empty ?a) (gripper-open ?a)
                 (not (spilled ?c))))

  ; The other way to assemble: take the caddy along on the robot's base, place each part into
  ; it at the part's own station, and drive the loaded caddy to inspection at the end.
  (:action load-caddy
    :parameters (?a - agent ?c - container)
    :precondition (and (at ?a ?c) (hand-empty ?a) (not (caddy-loaded ?a ?c)))
    :effect (caddy-loaded ?a ?c))

  ; Onboard, as place: the part held, and the case where the caddy on the tray holds no
  ; part yet.
  (:action place-onboard
    :parameters (?a - agent ?p - part ?c - container)
    :precondition (or (and (holding ?a ?p) (at ?a ?p) (caddy-loaded ?a ?c))
                      (and (holding ?a ?p) (at ?a ?p) (caddy-loaded ?a ?c)
                           (not (in screw1 ?c)) (not (in screw2 ?c)) (not (in smallgear ?c))
                           (not (in largegear ?c)) (not (in gearboxtop ?c))
                           (not (in gearboxbottom ?c))))
    :effect (and (in ?p ?c) (not (holding ?a ?p)) (not (grasping ?a ?p))
                 (not (grasp-from-top ?a ?p)) (hand-empty ?a) (gripper-open ?a)
                 (not (spilled ?c))))

  ; Two pre-conditions, as deliver's: any caddy on the tray, and a full one. The caddy
  ; arrives with what it held (not spilled).
  (:action deliver-onboard
    :parameters (?a - agent ?c - container ?from - location)
    :precondition (or (and (caddy-loaded ?a ?c) (at ?a ?from) (hand-empty ?a))
                      (and (caddy-loaded ?a ?c) (at ?a ?from) (hand-empty ?a)
                           (in screw1 ?c) (in screw2 ?c) (in smallgear ?c) (in largegear ?c)
                           (in gearboxtop ?c) (in gearboxbottom ?c)))
    :effect (and (on ?c inspection) (at ?a inspection) (not (at ?a ?from))
                 (not (caddy-loaded ?a ?c)) (not (spilled ?c))))

  ; deliver(agent, caddy): grasp the caddy and carry it onto the inspection station. Two
  ; pre-conditions: any caddy, and a full one (every part in it), which weighs twice as much
  ; and is balanced otherwise; a full caddy's deliver holds both. The caddy arrives with
  ; what it held (not spilled).
  (:action deliver
    :parameters (?a - agent ?c - container)
    :precondition (or (and (at ?a ?c) (hand-empty ?a) (not (caddy-loaded ?a ?c)))
                      (and (at ?a ?c) (hand-empty ?a) (not (caddy-loaded ?a ?c))
                           (in screw1 ?c) (in screw2 ?c) (in smallgear ?c) (in largegear ?c)
                           (in gearboxtop ?c) (in gearboxbottom ?c)))
    :effect (and (on ?c inspection) (at ?a inspection) (not (at ?a ?c))
                 (not (spilled ?c)))))
