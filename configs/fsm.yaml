# The grasp-trial state machine (paper, section 5.1), run by graspexp/fsm.py.
#
# states:    each non-terminal state has a handler (graspexp/trial.py) that returns one of the
#            events listed under `on`; the event names the next state. A transition is either
#            `event: next_state` or `event: {to: next_state, restart: state}` where `restart`
#            overrides the terminal's restart for that path only.
# terminal:  where a trial ends. `outcome` is the paper's class: s (success), e_r (robot error),
#            e_p (planner error) or ignored (not counted: pose-estimation failure, no IK).
#            `reason` is the logged reason (default: the terminal's name).
#            `restart` is the state the next trial starts at: the paper starts over at step ii
#            (sample_grasp) after an error, or at step i (estimate_pose) if the object moved.
#            `relocate: true` means the supervisor moves the object to a new random pose before
#            the next trial (which then must restart at the initial state).
initial: estimate_pose

states:
  estimate_pose:
    doc: Estimate the object's pose from the stereo images and align the grasp density.
    on: {ok: sample_grasp, failed: pose_estimation_failed}
  sample_grasp:
    doc: >-
      Draw a grasp from the aligned density, or in best-achievable mode the first reachable
      grasp of a set sorted by decreasing density; `none` when no grasp of the set is reachable.
    on: {ok: plan, none: no_reachable_grasp}
  plan:
    doc: Joint-space RRT-Connect to the grasp against the planner's world model.
    on:
      ok: approach
      collision_floor: planner_collision_floor
      collision_object: planner_collision_object
      no_path: planner_no_path
      no_ik: no_ik
  approach:
    doc: Move the gripper to the grasp pose, watching the force-torque residual.
    on: {ok: close, ft_collision: ft_collision, supervisor_collision: supervisor_collision}
  close:
    doc: Close the fingers; a finger gap near zero is a void grasp.
    on: {ok: lift, void: void_grasp, ft_collision: ft_collision}
  lift:
    doc: Lift the object; fingers that can close further mean it slipped out.
    on: {ok: drop, slipped: slipped}
  drop:
    doc: Open the gripper about 0.5 m above the floor; a failed drop is still a success.
    on: {ok: success, failed: success_not_dropped}

terminal:
  success: {outcome: s, restart: estimate_pose}
  success_not_dropped: {outcome: s, restart: estimate_pose, relocate: true}
  pose_estimation_failed: {outcome: ignored, restart: estimate_pose, relocate: true}
  no_reachable_grasp: {outcome: ignored, restart: estimate_pose, relocate: true}
  no_ik: {outcome: ignored, restart: sample_grasp}
  planner_collision_floor: {outcome: e_p, restart: sample_grasp}
  planner_collision_object: {outcome: e_p, restart: sample_grasp}
  planner_no_path: {outcome: e_p, restart: sample_grasp}
  ft_collision: {outcome: e_r, restart: estimate_pose}
  supervisor_collision: {outcome: e_r, restart: estimate_pose}
  void_grasp: {outcome: e_r, restart: estimate_pose}
  slipped: {outcome: e_r, restart: estimate_pose}
