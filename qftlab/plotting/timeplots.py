"""Time-domain and workspace plots of the arm."""

from __future__ import annotations

import numpy as np

from .style import subplots

__all__ = ["plot_joint_response", "plot_arm_poses", "plot_energy", "plot_mass_matrix_check"]


def _axes(ax, nrows=1, **kw):
    if ax is None:
        fig, ax = subplots(nrows, 1, **kw)
    else:
        fig = np.ravel(ax)[0].figure
    return fig, ax


def plot_joint_response(df, columns=(("q1", "q2"), ("qd1", "qd2")), labels=None, ax=None,
                        title=None):
    """Joint signals of a simulation DataFrame against time, one axis per group.

    Parameters
    ----------
    df : pandas.DataFrame
        With column ``t`` (s) and the named columns.
    columns : sequence of sequences of str
        One group of columns per axis.
    labels : sequence of str, optional
        y-axis labels with units, one per group.
    ax : sequence of matplotlib axes, optional
    title : str, optional

    Returns
    -------
    fig, axes
    """
    default_units = {"q": "angle (rad)", "qd": "rate (rad/s)", "tau": "torque (N·m)"}
    fig, axes = _axes(ax, nrows=len(columns), width="single", sharex=True)
    axes = np.atleast_1d(axes)
    for i, (a, group) in enumerate(zip(axes, columns, strict=True)):
        for col in group:
            a.plot(df["t"], df[col], label=col)
        if labels is not None:
            a.set_ylabel(labels[i])
        else:
            a.set_ylabel(default_units.get(group[0].rstrip("0123456789"), group[0]))
        a.legend(loc="best")
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    return fig, axes


def plot_arm_poses(arm, q, n_poses=12, ax=None, title=None):
    """Stroboscopic drawing of the arm: links at ``n_poses`` instants and the tip path.

    Parameters
    ----------
    arm : qftlab.robot.TwoLinkArm
    q : ndarray, shape (N, 2)
        Joint angles in rad along the motion.
    n_poses : int
        Number of arm drawings, evenly spread over the motion.

    Returns
    -------
    fig, ax
    """
    q = np.asarray(q, dtype=float)
    fig, ax = _axes(ax, width="single", height=3.2)
    x, y = arm.forward_kinematics(q)
    ax.plot(x, y, color="tab:blue", lw=0.7, label="tip path")
    idx = np.linspace(0, len(q) - 1, n_poses).round().astype(int)
    ex = arm.l1 * np.cos(q[idx, 0])
    ey = arm.l1 * np.sin(q[idx, 0])
    for k, i in enumerate(idx):
        shade = str(0.75 * (1 - k / max(n_poses - 1, 1)))
        ax.plot([0, ex[k], x[i]], [0, ey[k], y[i]], "-o", color=shade, ms=2, lw=1.0)
    reach = arm.l1 + arm.l2
    ax.set_xlim(-1.1 * reach, 1.1 * reach)
    ax.set_ylim(-1.1 * reach, 1.1 * reach)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    if title:
        ax.set_title(title)
    return fig, ax


def plot_energy(t, energy, ax=None, title=None):
    """Deviation of the total energy from its initial value (J) against time (s)."""
    fig, ax = _axes(ax, width="single", height=2.2)
    e = np.asarray(energy, dtype=float)
    ax.plot(t, e - e[0])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("E(t) − E(0) (J)")
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    if title:
        ax.set_title(title)
    return fig, ax


def plot_mass_matrix_check(q2, eigenvalues, ax=None, title=None):
    """Eigenvalues of M(q) (kg·m²) against the elbow angle q2 (rad)."""
    fig, ax = _axes(ax, width="single", height=2.2)
    ev = np.asarray(eigenvalues, dtype=float)
    ax.plot(q2, ev[:, 0], label="λ min")
    ax.plot(q2, ev[:, 1], label="λ max")
    ax.set_xlabel("elbow angle q2 (rad)")
    ax.set_ylabel("eigenvalue of M (kg·m²)")
    ax.set_ylim(bottom=0)
    ax.legend(loc="best")
    if title:
        ax.set_title(title)
    return fig, ax
