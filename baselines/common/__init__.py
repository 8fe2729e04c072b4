"""What the learned baselines share: backbones (a pure-torch sparse U-Net and PointNet++),
training data and batches (:mod:`train_data`), the optimisation loop and checkpoint state
(:mod:`training`), the learning-rate schedule and per-point axis votes (:mod:`votes`), and the
base class of the learned methods: recipe, seeding, batches and state (:mod:`learned`)."""
