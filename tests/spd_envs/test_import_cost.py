"""``import spd_envs`` and ``import methods`` load none of the heavy optional layers."""

import subprocess
import sys
import textwrap


def test_importing_the_envs_and_methods_loads_no_table_plot_or_physics_library():
    heavy = ["pandas", "sklearn", "matplotlib", "mujoco", "torch"]
    code = textwrap.dedent(f"""
        import sys
        import spd_envs, spd_envs.robot, methods, methods.registry
        print([m for m in {heavy!r} if m in sys.modules])
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_demonstrations_table_still_comes_as_a_dataframe():
    import numpy as np
    import pandas as pd

    from spd_envs import Demonstration

    frame = Demonstration(t=np.arange(3.0), X=np.broadcast_to(np.eye(2), (3, 2, 2))).to_frame()
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == ["t", "X_00", "X_01", "X_11"]
