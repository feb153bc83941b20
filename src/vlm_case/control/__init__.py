"""Controllers behind one interface: VLM-CASE-MPC and its baselines, VLM-MPC, pure pursuit.

``base`` holds the interface (observation and theta in, action and diagnostics out);
``mpc`` the CasADi MPC family (VLM-CASE-MPC, Base, Fixed-Envelope, the two ablations);
``vlm_mpc`` the VLM-MPC baseline; ``pure_pursuit`` the reference controller; ``filtered``
the envelope's safety filter around any of them. Each controller's settings are in its
``config`` module, the ``controller`` section that picks one in ``config``, and ``registry``
builds it from the sections it needs.
"""
