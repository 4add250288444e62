"""Log-distance path loss with a loss per wall: the alternative to the disk (``radio.model: pathloss``).

Model: the log-normal received-power model of the DARPA SubT virtual challenge (osrf/subt
``subt_rf_interface``, ``range_model::log_normal_received_power``: PL = L0 + 10 n log10(d), d0 = 1 m;
its visibility model raises n with an occlusion cost instead) without the shadowing term, plus the wall
term of the multi-wall model (Seidel and Rappaport 1992, a fixed attenuation per wall crossed):

    PL(d) = PL(d0) + 10 * n * log10(d / d0) + wall_loss_db * walls      [dB]
    received  iff  tx_power_dbm - PL(d) >= sensitivity_dbm

``walls`` is the number of walls the straight line between the two nodes crosses (world/radio.py,
``Medium.walls``). So that ``range_m`` keeps its meaning (and ``--range`` still sweeps it), the transmit
power is not a free parameter: it is the one at which the received power reaches the sensitivity at
exactly ``range_m`` with line of sight, tx_power_dbm = sensitivity_dbm + PL(range_m). A frame then
crosses d metres through k walls iff d * 10^(k * wall_loss_db / (10 n)) <= range_m: with n = 2 and 5 dB
walls one wall shrinks the reach to 0.56 range_m, two to 0.32 range_m. The reference distance d0, PL(d0)
and the sensitivity only set the absolute dBm scale of ``rx_power_dbm``; they do not change which frames
arrive. The formula is used for every d > 0 (no near-field clamp), so the reach is range_m even below d0.
"""
from __future__ import annotations

import math

D0_M = 1.0
PL_D0_DB = 40.05  # free space at 1 m and 2.4 GHz: 20 log10(4 pi d0 f / c)
SENSITIVITY_DBM = -90.0  # a typical 802.11 / 802.15.4 receiver at its lowest rate


class LogDistance:
    """Log-distance path loss with exponent ``exponent`` and ``wall_loss_db`` per wall crossed, calibrated
    so that line-of-sight frames reach exactly ``range_m``."""

    def __init__(self, range_m: float, exponent: float = 2.0, wall_loss_db: float = 5.0, d0_m: float = D0_M,
                 pl_d0_db: float = PL_D0_DB, sensitivity_dbm: float = SENSITIVITY_DBM):
        if not (range_m > 0 and exponent > 0 and wall_loss_db >= 0 and d0_m > 0):
            raise ValueError(f"path loss needs range_m > 0, exponent > 0, wall_loss_db >= 0 and d0_m > 0, got "
                             f"{range_m}, {exponent}, {wall_loss_db}, {d0_m}")
        self.range_m = float(range_m)
        self.exponent = float(exponent)
        self.wall_loss_db = float(wall_loss_db)
        self.d0_m = float(d0_m)
        self.pl_d0_db = float(pl_d0_db)
        self.sensitivity_dbm = float(sensitivity_dbm)
        self.tx_power_dbm = self.sensitivity_dbm + self.path_loss_db(self.range_m)

    def path_loss_db(self, d: float, walls: int = 0) -> float:
        """PL(d) in dB over distance ``d`` (m) through ``walls`` walls (-inf at d = 0)."""
        if d <= 0.0:
            return -math.inf
        return self.pl_d0_db + 10.0 * self.exponent * math.log10(d / self.d0_m) + self.wall_loss_db * walls

    def rx_power_dbm(self, d: float, walls: int = 0) -> float:
        """Received power in dBm."""
        return self.tx_power_dbm - self.path_loss_db(d, walls)

    def received(self, d: float, walls: int = 0) -> bool:
        """Whether a frame over ``d`` metres through ``walls`` walls reaches the sensitivity."""
        # 1e-9 dB of slack: a frame at exactly range_m with line of sight arrives despite float rounding
        return self.rx_power_dbm(d, walls) >= self.sensitivity_dbm - 1e-9

    def reach_m(self, walls: int = 0) -> float:
        """The longest distance a frame gets through ``walls`` walls."""
        return self.range_m * 10.0 ** (-self.wall_loss_db * walls / (10.0 * self.exponent))
