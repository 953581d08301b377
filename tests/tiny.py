"""The tiny case the run-workflow tests share: one particle, 24 surface nodes, a coarse
mesh, so that a run takes a second or two."""


def tiny_case(t_end: float, dt: float = 0.01, mesh: str = "", time: str = "",
              output: str = "", start: str = "circle") -> str:
    """TOML text of the tiny case; ``mesh``, ``time`` and ``output`` are extra lines of
    those sections; ``start`` its ``start.shape`` (the workflow tests start from circles,
    the 24 nodes of the case; "" leaves the section out, the default auto)."""
    return f"""
[flow]
Re = 0.125
Ca = 0.2
[channel]
H = 4.0
L = 8.0
[[particles]]
center = [4.0, 2.0]
[mesh]
surface_nodes = 24
far_size = 1.0
grading = 0.5
{mesh}
[time]
t_end = {t_end}
dt = {dt}
{time}
[output]
{output}
""" + (f"[start]\nshape = '{start}'\n" if start else "")
