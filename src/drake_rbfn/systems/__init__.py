"""The LeafSystems of the closed loop, one a file. Each is built from what it needs - a
mechanism model, gains, sizes, its own config (``RbfnConfig``, ``SlotineLiConfig``) - never
from a scenario; ``diagram.py`` wires them.

* :mod:`.trajectory_source` - ``TrajectorySource``, the desired joint motion of a task path;
* :mod:`.sliding_reference` - ``SlidingReference``, errors, sliding variable, reference motion;
* :mod:`.computed_torque_reference` - ``ComputedTorqueReference`` (the CTC's, eq 57);
* :mod:`.nominal_dynamics` - ``NominalDynamics``, the model-based torque;
* :mod:`.rbfn_bank` - ``RbfnBank``, an adaptive RBF network per active joint;
* :mod:`.slotine_li` - ``SlotineLiController``, the adaptive model torque ``Y_a theta_hat``;
* :mod:`.pd_feedback` - ``PdFeedback``, ``-K r``;
* :mod:`.reduced_plant` - ``ReducedPlant``, the closed-chain dynamics in (q_a, v_a);
* :mod:`.joint_observer` - ``JointStateObserver``, joint velocities (and a lumped disturbance)
  from the encoder and the commands, with ``EstimatorConfig``;
* :mod:`.delay_predictor` - ``DelayPredictor``, the state of now over a known delay;
* :mod:`.joint_friction`, :mod:`.disturbance` - ``JointFriction``, ``StepDisturbance``;
* :mod:`.linear_map`, :mod:`.model_workspace`, :mod:`.joint_model` - helpers of the systems above.

May import: :mod:`drake_rbfn.mechanisms` (never the pipeline, :mod:`drake_rbfn.viz` or
:mod:`drake_rbfn.studies`).
"""
