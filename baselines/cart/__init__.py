"""Cart (Command-driven articulated object manipulation, CVPR 2023): Seg-Net, Art-Net, TTSA.

Internal API (README.md in this folder): :func:`baselines.cart.config.recipe`,
:func:`baselines.cart.train.train_cart`, :class:`baselines.cart.infer.CartModel`,
:func:`baselines.cart.checkpoint.save_cart` / :func:`~baselines.cart.checkpoint.load_cart`.
The registered predictors "cart" and "cart-no-ttsa" live in :mod:`baselines.cart.method`.
"""
