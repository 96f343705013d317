"""Test and benchmark support that is not part of the installed package: the same mechanism in
MuJoCo (mujoco_model), an independent physics engine to check the model against. Imported as
``support`` by the tests (pytest puts test/ on sys.path) and by bench/ scripts (which add test/)."""
