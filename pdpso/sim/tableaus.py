"""Butcher tableaus of the embedded Runge–Kutta pairs the adaptive integrator can use.

Verner's 7(6) (the default: fewest stages at the tolerances tuning and reproduction use) and
Dormand–Prince 5(4), each with the weights of its error estimate, and the names that select them
(``integrator="vern7"``, ``"dopri5"``, or ``"adaptive"`` for the default).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Array = np.ndarray


@dataclass(frozen=True)
class Tableau:
    """An explicit embedded Runge–Kutta pair with an error estimate of order ``error_order``.

    Stages K_0 … K_{s−1} with K_0 = f(t, y); the step is y_new = y + h Σ b_i K_i; K_s = f(t + h,
    y_new) is computed in every step (it is the next step's K_0: first same as last), and the
    error estimate is h Σ e_i K_i over i = 0 … s.
    """

    name: str
    title: str  # what reports call it
    c: Array  # (s,) stage times
    a: Array  # (s, s) strictly lower triangular stage weights
    b: Array  # (s,) solution weights
    e: Array  # (s + 1,) error-estimate weights (the last one multiplies K_s)
    order: int  # order of the propagated solution
    error_order: int  # order of the embedded solution

    @property
    def stages(self) -> int:
        return self.c.size

    def check(self) -> None:
        """Row sums, the first order conditions, and the embedded weights summing to zero."""
        s = self.stages
        assert self.a.shape == (s, s) and self.e.shape == (s + 1,)
        assert np.allclose(self.a.sum(axis=1), self.c, atol=1e-12)
        assert np.isclose(self.b.sum(), 1.0, atol=1e-12)
        assert np.isclose(self.b @ self.c, 0.5, atol=1e-12)
        assert abs(self.e.sum()) < 1e-12


def _lower(rows: list[list[float]]) -> Array:
    s = len(rows)
    a = np.zeros((s, s))
    for i, row in enumerate(rows):
        a[i, : len(row)] = row
    return a


# Dormand & Prince (1980), the 5(4) pair of MATLAB's ode45 and scipy's RK45.
_DP5_B = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
DOPRI5 = Tableau(
    name="dopri5",
    title="Dormand–Prince 5(4)",
    c=np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0]),
    a=_lower(
        [
            [],
            [1 / 5],
            [3 / 40, 9 / 40],
            [44 / 45, -56 / 15, 32 / 9],
            [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
            [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
        ]
    ),
    b=np.array(_DP5_B),
    e=np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40]),
    order=5,
    error_order=4,
)

# Verner's "most efficient" 7(6) pair (J. H. Verner, RKV76.IIa Efficient, 2006), 10 stages.
_V7_B = np.zeros(10)
_V7_B[[0, 3, 4, 5, 6, 7, 8]] = [
    0.04715561848627222170431765108838175679569,
    0.2575056429843415189596436101037687580986,
    0.2621665397741262047713863095764527711129,
    0.1521609265673855740323133199165117535523,
    0.4939969170032484246907175893227876844296,
    -0.2943031171403250441557244744092703429139,
    0.08131747232495109999734599440136761892478,
]
_V7_BHAT = np.zeros(10)
_V7_BHAT[[0, 3, 4, 5, 6, 9]] = [
    0.04460860660634117628731817597479197781432,
    0.2671640378571372680509102260943837899738,
    0.2201018300177293019979715776650753096323,
    0.2188431703143156830983120833512893824578,
    0.2289871705411202883378173889763552365362,
    0.02029518466335628222767054793810430358554,
]
VERN7 = Tableau(
    name="vern7",
    title="Verner's 7(6) Runge–Kutta pair",
    c=np.array(
        [
            0.0,
            0.005,
            0.1088888888888888888888888888888888888889,
            0.1633333333333333333333333333333333333333,
            0.4555,
            0.6095094489978381317087004421486024949638,
            0.884,
            0.925,
            1.0,
            1.0,
        ]
    ),
    a=_lower(
        [
            [],
            [0.005],
            [-1.076790123456790123456790123456790123457, 1.185679012345679012345679012345679012346],
            [0.04083333333333333333333333333333333333333, 0.0, 0.1225],
            [
                0.6389139236255726780508121615993336109954,
                0.0,
                -2.455672638223656809662640566430653894211,
                2.272258714598084131611828404831320283215,
            ],
            [
                -2.661577375018757131119259297861818119279,
                0.0,
                10.80451388645613769565396655365532838482,
                -8.353914657396199411968048547819291691541,
                0.8204875949566569791420417341743839209619,
            ],
            [
                6.067741434696770992718360183877276714679,
                0.0,
                -24.71127363591108579734203485290746001803,
                20.42751793078889394045773111748346612697,
                -1.906157978816647150624096784352757010879,
                1.006172249242068014790040335899474187268,
            ],
            [
                12.05467007625320299509109452892778311648,
                0.0,
                -49.75478495046898932807257615331444758322,
                41.14288863860467663259698416710157354209,
                -4.461760149974004185641911603484815375051,
                2.042334822239174959821717077708608543738,
                -0.09834843665406107379530801693870224403537,
            ],
            [
                10.13814652288180787641845141981689030769,
                0.0,
                -42.64113603171750214622846006736635730625,
                35.76384003992257007135021178023160054034,
                -4.348022840392907653340370296908245943710,
                2.009862268377035895441943593011827554771,
                0.3487490460338272405953822853053145879140,
                -0.2714390051048312842371587140910297407572,
            ],
            [
                -45.03007203429867712435322405073769635151,
                0.0,
                187.3272437654588840752418206154201997384,
                -154.0288236935018690596728621034510402582,
                18.56465306347536233859492332958439136765,
                -7.141809679295078854925420496823551192821,
                1.308808578161378625114762706007696696508,
            ],
        ]
    ),
    b=_V7_B,
    e=np.append(_V7_B - _V7_BHAT, 0.0),
    order=7,
    error_order=6,
)
TABLEAUS = {t.name: t for t in (DOPRI5, VERN7)}
DEFAULT_TABLEAU = VERN7  # what ``integrator="adaptive"`` means


def tableau(name: str) -> Tableau:
    """The pair an integrator name selects: ``"adaptive"`` (the default pair) or its name."""
    return DEFAULT_TABLEAU if name == "adaptive" else TABLEAUS[name]
