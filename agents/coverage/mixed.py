"""Mixed coverage (§5.5): static sensors on the peaks of R-hat, robots cover the rest.

Static sensors use the range model of Eq. 50; the highly informative region is
{x : R-hat(x) > R_MIN}; sensors are added until the joint coverage (Eq. 52) of that region
reaches the threshold C_th (Eq. 51).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter

from beaconswarm.agents.coverage.params import RangeSensorParams
from beaconswarm.agents.coverage.sensing import joint_range_coverage
from beaconswarm.agents.coverage.space import Grid


def _model(model_values: np.ndarray, grid: Grid) -> np.ndarray:
    values = np.asarray(model_values, dtype=float).reshape(-1)
    if values.shape != (len(grid.centres),):
        raise ValueError(f"model_values must have one value per grid cell ({len(grid.centres)}), got {values.shape}")
    return np.where(grid.free, np.nan_to_num(values, nan=0.0), 0.0)


def informative_region(model_values: np.ndarray, grid: Grid, r_min: float) -> np.ndarray:
    """Flat indices of the cells with R-hat > R_MIN."""
    return np.nonzero(_model(model_values, grid) > r_min)[0]


def peak_sites(model_values: np.ndarray, grid: Grid, r_min: float, footprint: float) -> np.ndarray:
    """s_i = argmax of R-hat locally: grid cells that are the maximum within ``footprint`` (m)
    and above R_MIN, highest first. -> (K, 2)."""
    values = _model(model_values, grid)
    size = max(3, 2 * int(round(footprint / grid.spacing)) + 1)
    field = values.reshape(grid.shape)
    peaks = (field == maximum_filter(field, size=size, mode="constant", cval=-np.inf)) & (field > r_min)
    flat = np.nonzero(peaks.ravel())[0]
    flat = flat[np.argsort(-values[flat], kind="stable")]
    return grid.centres[flat]


def region_coverage(region: np.ndarray, grid: Grid, sensors: np.ndarray, params: RangeSensorParams) -> float:
    """Eq. 51's left side: min over the region's cells of the joint coverage (Eq. 52); 1 if empty."""
    if len(region) == 0:
        return 1.0
    return float(joint_range_coverage(grid.centres[region], sensors, params).min())


def place_static_sensors(
    model_values: np.ndarray,
    grid: Grid,
    r_min: float,
    threshold: float,
    params: RangeSensorParams,
    max_sensors: int = 50,
) -> tuple[np.ndarray, float]:
    """Sensors at the peaks of R-hat, then greedily at the worst-covered informative cell until
    Eq. 51 holds (or ``max_sensors``). -> ((K, 2) sites, achieved min coverage)."""
    if not 0.0 <= threshold <= 1.0:
        raise ValueError(f"threshold (C_th) must be in [0, 1], got {threshold}")
    if max_sensors < 0:
        raise ValueError(f"max_sensors must be >= 0, got {max_sensors}")
    region = informative_region(model_values, grid, r_min)
    sites = list(peak_sites(model_values, grid, r_min, params.r + params.r_l)[:max_sensors])
    while len(region) and len(sites) < max_sensors:
        covered = joint_range_coverage(grid.centres[region], np.array(sites).reshape(-1, 2), params)
        if covered.min() >= threshold:
            break
        sites.append(grid.centres[region[int(np.argmin(covered))]])
    sites_array = np.array(sites, dtype=float).reshape(-1, 2)
    return sites_array, region_coverage(region, grid, sites_array, params)


def residual_density(model_values: np.ndarray, grid: Grid, sensors: np.ndarray, params: RangeSensorParams) -> np.ndarray:
    """What the robots still have to cover: R-hat (1 - C_static). (ny * nx,)."""
    values = _model(model_values, grid)
    return values * (1.0 - joint_range_coverage(grid.centres, sensors, params))
