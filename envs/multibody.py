"""Planar multibody dynamics of a tree of serial chains on a fixed base (docs/models.md, "Dynamics").

    M(q) q'' + C(q, q') q' + G(q) + F_K(q) + D q' = A tau + J_c(q)^T f_c        (paper eq. (dynamics))

Conventions: joint ``i`` rotates link ``i`` relative to its parent link (``parent[i] = -1``: relative
to the base's x axis), counter-clockwise positive, angles in rad, SI units; gravity ``g`` acts along
-y. Parents precede their children in the joint order.

How it is computed: the absolute link angles are ``theta = T q`` with the constant path matrix
``T[j, k] = 1`` when joint ``k`` lies on the path from the base to link ``j``. In absolute angles the
kinetic energy of a planar tree is ``1/2 theta'^T H(theta) theta'`` with
``H_jk = h_jk cos(theta_j - theta_k)`` and a constant ``h``, the gravity potential is
``sum_j beta_j sin(theta_j)``; then ``M = T^T H T``, ``C = T^T C_theta T`` with
``C_theta[j, k] = h_jk sin(theta_j - theta_k) theta_k'`` (this choice gives ``dM/dt - 2C`` skew, the
passivity property), ``G = T^T (beta * cos theta)``.

Every method takes arrays with any leading batch axes: ``q`` and ``qd`` of shape ``(..., n)``.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels, dispatch
from .coupling import KERNEL_NONE, CouplingModel
from .effects import ModelEffects

__all__ = ["CouplingElement", "Wall", "MultibodyModel"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CouplingElement:
    """One coupling element ``U = k * phi(delta)`` with ``delta = c @ q - rest``.

    ``c`` (n,) selects the coupled-coordinate difference, ``rest`` (rad) is its value at rest,
    ``k`` the model's own stiffness (units of J per unit ``phi``).
    """

    model: CouplingModel
    c: tuple[float, ...]
    rest: float
    k: float
    label: str = ""
    links: tuple[int, int] | None = None  # the two coupled links, for drawing


@dataclass(frozen=True)
class Wall:
    """A rigid stop on the absolute angle of one link, felt at radius ``radius`` (m).

    Penetration ``p = side * (theta_link - angle) * radius`` (m); when ``p > 0`` the normal force is
    ``f = max(0, stiffness * p + damping * p')`` (N, only pushing); it acts as the generalized force
    of the potential ``1/2 stiffness p^2`` on the link's absolute angle.
    """

    link: int
    angle: float
    radius: float
    stiffness: float
    damping: float
    side: float = 1.0


@dataclass(frozen=True, eq=False)
class MultibodyModel:
    """A planar tree of rigid links with joint springs, couplings, damping and walls.

    Shapes: ``n`` joints, ``m`` actuators, ``E`` coupling elements, ``W`` walls. ``damping`` is the
    (n, n) matrix ``D`` in N m s/rad; ``actuated`` the joint index of each actuator (defines ``A``);
    ``locked`` joints are held still (``q'' = 0``; used for the testbed's clamp). ``effects``
    (a :class:`~softrigid.envs.effects.ModelEffects`, None for the ideal plant) adds friction,
    backlash and viscoelastic couplings; its states extend the state: ``x`` is then
    (B, :attr:`state_dim`) with ``(q, q')`` first (:meth:`initial_state`).
    """

    parent: tuple[int, ...]
    length: tuple[float, ...]
    mass: tuple[float, ...]
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    gravity: float
    joint_stiffness: tuple[float, ...]
    joint_rest: tuple[float, ...]
    damping: Any  # (n, n) array
    actuated: tuple[int, ...]
    couplings: tuple[CouplingElement, ...] = ()
    walls: tuple[Wall, ...] = ()
    locked: tuple[bool, ...] | None = None
    effects: ModelEffects | None = None
    # Derived constants (h, beta, T, ...), built in __post_init__: not an init field, so
    # ``dataclasses.replace`` builds a new one instead of sharing this model's.
    _derived: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.parent)
        for i, p in enumerate(self.parent):
            if not (-1 <= p < i):
                raise ValueError(
                    f"parent[{i}]={p}: every joint's parent must come before it (or be -1 for the "
                    "base)"
                )
        for name in ("length", "mass", "com", "inertia", "joint_stiffness", "joint_rest"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} has {len(getattr(self, name))} entries, expected {n}")
        D = np.array(self.damping, dtype=np.float64)
        if D.shape != (n, n):
            raise ValueError(f"damping has shape {D.shape}, expected ({n}, {n})")
        object.__setattr__(self, "damping", D)
        D.setflags(write=False)
        if self.locked is None:
            object.__setattr__(self, "locked", (False,) * n)
        if len(self.locked) != n:
            raise ValueError(f"locked has {len(self.locked)} entries, expected {n}")
        for a in self.actuated:
            if not 0 <= a < n:
                raise ValueError(f"actuated joint {a} does not exist (n = {n})")
        for e in self.couplings:
            if len(e.c) != n:
                raise ValueError(f"coupling {e.label!r}: c has {len(e.c)} entries, expected {n}")
        fx = self.effects
        if fx is not None:
            if fx.n_maxwell not in (0, len(self.couplings)):
                raise ValueError(
                    f"effects has {fx.n_maxwell} Maxwell branches, expected 0 or one per coupling "
                    f"element ({len(self.couplings)})"
                )
            for j in fx.friction_joints:
                if self.locked is not None and self.locked[j]:
                    raise ValueError(f"effects: joint {j} has friction but is locked")
            for j in fx.friction_joints + fx.backlash_joints:
                if j not in self.actuated:
                    raise ValueError(
                        f"effects: joint {j} has friction or backlash but is not actuated "
                        f"(actuated: {self.actuated})"
                    )
        self._build()

    # ----------------------------------------------------------------- constant structure
    def _build(self) -> None:
        n = self.n
        T = path_matrix(self.parent)
        l = np.array(self.length)
        m = np.array(self.mass)
        c = np.array(self.com)
        # lever[i, j]: distance along link j to the point of link i's mass (l_j for strict
        # ancestors, c_i for j = i).
        lever = T * l[None, :]
        lever[np.arange(n), np.arange(n)] = c
        h = np.einsum("i,ij,ik->jk", m, lever, lever) + np.diag(self.inertia)
        beta = self.gravity * (m @ lever)
        A = np.zeros((n, len(self.actuated)))
        for col, j in enumerate(self.actuated):
            A[j, col] = 1.0
        E = len(self.couplings)
        cc = np.array([e.c for e in self.couplings], dtype=np.float64).reshape(E, n)
        cache: dict[str, Any] = {}
        object.__setattr__(self, "_derived", cache)
        cache.update(
            T=T,
            h=h,
            beta=beta,
            A=A,
            cc=cc,
            crest=np.array([e.rest for e in self.couplings], dtype=np.float64),
            ck=np.array([e.k for e in self.couplings], dtype=np.float64),
            kd=np.array(self.joint_stiffness, dtype=np.float64),
            qrest=np.array(self.joint_rest, dtype=np.float64),
        )
        for arr in cache.values():
            arr.setflags(write=False)
        cache["unactuated"] = tuple(i for i in range(n) if i not in self.actuated)

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.parent)

    @property
    def m(self) -> int:
        """Number of actuators."""
        return len(self.actuated)

    @property
    def T(self) -> Array:
        """(n, n) path matrix: ``theta = T q``."""
        return self._derived["T"]

    @property
    def A(self) -> Array:
        """(n, m) actuation selection matrix."""
        return self._derived["A"]

    @property
    def unactuated(self) -> tuple[int, ...]:
        """Joint indices of ``q_u``."""
        return self._derived["unactuated"]

    @property
    def state_dim(self) -> int:
        """Columns of a state ``x``: ``2n``, plus the effects' states (``effects.extra_states``):
        ``[q (n), q' (n), z (E), phi (nb), phi' (nb), dissipated energy (1)]``."""
        return 2 * self.n + (0 if self.effects is None else self.effects.extra_states())

    def initial_state(self, q: ArrayLike, qd: ArrayLike | None = None) -> Array:
        """States (B, :attr:`state_dim`) at ``q`` (B, n), ``qd`` (default 0) with the effects'
        states at rest: each Maxwell branch relaxed (``z = delta``), each gear in the middle of
        its play (``phi = phi' = 0``), nothing dissipated yet."""
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        x = np.zeros((q.shape[0], self.state_dim))
        x[:, : self.n] = q
        if qd is not None:
            x[:, self.n : 2 * self.n] = qd
        self.relax_effects(x)
        return x

    def relax_effects(self, x: Array, rows: Any = slice(None)) -> None:
        """Put the effects' states of ``x[rows]`` at rest for their ``q`` (see
        :meth:`initial_state`), in place."""
        fx = self.effects
        if fx is None:
            return
        n, nz = self.n, fx.n_maxwell
        x[rows, 2 * n :] = 0.0
        if nz:
            x[rows, 2 * n : 2 * n + nz] = self.coupling_deltas(x[rows, :n])

    @property
    def compiled(self) -> bool:
        """True when every coupling model has a compiled form (else the NumPy path runs)."""
        return all(e.model.kernel_id != KERNEL_NONE for e in self.couplings)

    @property
    def h(self) -> Array:
        """(n, n) constant inertia coefficients: ``H_jk = h_jk cos(theta_j - theta_k)``, kg m^2."""
        return self._derived["h"]

    @property
    def beta(self) -> Array:
        """(n,) gravity coefficients: ``U_G = sum_j beta_j sin(theta_j)``, J."""
        return self._derived["beta"]

    @property
    def force_scale(self) -> float:
        """A typical generalized force of the model (N m per rad): gravity, joint springs and
        couplings at rest, summed; what makes a force tolerance relative."""
        c = self._derived
        return float(
            np.abs(c["beta"]).sum()
            + np.abs(c["kd"]).sum()
            + sum(abs(e.k * e.model.ddphi0) for e in self.couplings)
        )

    @property
    def kernel_model(self) -> _kernels.KernelModel:
        """This model as the compiled kernels see it (a NamedTuple of arrays)."""
        km = self._derived.get("kernel_model")
        if km is None:
            c = self._derived
            walls = self.walls
            h = c["h"]
            iu, ju = np.nonzero(np.triu(h != 0.0, k=1))
            km = _kernels.KernelModel(
                parent=np.array(self.parent, dtype=np.int64),
                h=h,
                pair_i=iu.astype(np.int64),
                pair_j=ju.astype(np.int64),
                pair_h=np.ascontiguousarray(h[iu, ju]),
                beta=c["beta"],
                kd=c["kd"],
                qrest=c["qrest"],
                D=self.damping,
                free=~np.array(self.locked, dtype=np.bool_),
                cc=c["cc"],
                crest=c["crest"],
                ck=c["ck"],
                ckind=np.array([e.model.kernel_id for e in self.couplings], dtype=np.int64),
                cpar=np.array([e.model.kernel_param for e in self.couplings], dtype=np.float64),
                clo=np.array([e.model.valid_range[0] for e in self.couplings], dtype=np.float64),
                chi=np.array([e.model.valid_range[1] for e in self.couplings], dtype=np.float64),
                wlink=np.array([w.link for w in walls], dtype=np.int64),
                wangle=np.array([w.angle for w in walls], dtype=np.float64),
                wradius=np.array([w.radius for w in walls], dtype=np.float64),
                wk=np.array([w.stiffness for w in walls], dtype=np.float64),
                wd=np.array([w.damping for w in walls], dtype=np.float64),
                wside=np.array([w.side for w in walls], dtype=np.float64),
            )
            self._derived["kernel_model"] = km
        return km

    @property
    def kernel_params(self) -> tuple[Array, NDArray[np.int64], NDArray[np.float64]]:
        """``(fp, ip, tag)``: :attr:`kernel_model` packed for the compiled kernels
        (``_kernels.pack``)."""
        packed = self._derived.get("packed")
        if packed is None:
            packed = _kernels.pack(self.kernel_model)
            self._derived["packed"] = packed
        return packed

    @property
    def effects_params(self) -> NDArray[np.float64]:
        """:attr:`effects` packed for the compiled kernels (``ModelEffects.pack``; an empty
        effect set without effects)."""
        ep = self._derived.get("effects_params")
        if ep is None:
            ep = (self.effects or ModelEffects()).pack()
            ep.setflags(write=False)
            self._derived["effects_params"] = ep
        return ep

    @property
    def valid_range(self) -> tuple[Array, Array]:
        """``(low, high)`` (E,) each: the open valid range of every coupling element's delta."""
        km = self.kernel_model
        return km.clo, km.chi

    # ----------------------------------------------------------------- kinematics
    def absolute_angles(self, q: ArrayLike) -> Array:
        """Absolute link angles ``theta = T q`` (..., n), rad."""
        return np.asarray(q, dtype=np.float64) @ self.T.T

    def forward_kinematics(self, q: ArrayLike) -> Array:
        """Joint and tip positions of every link, (..., n, 2, 2): ``[..., i, 0]`` is link ``i``'s
        joint, ``[..., i, 1]`` its tip, in m in the base frame."""
        theta = self.absolute_angles(q)
        e = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (..., n, 2)
        tips = np.empty(theta.shape + (2,))
        joints = np.empty_like(tips)
        length = np.array(self.length)
        for i, p in enumerate(self.parent):
            joints[..., i, :] = 0.0 if p < 0 else tips[..., p, :]
            tips[..., i, :] = joints[..., i, :] + length[i] * e[..., i, :]
        return np.stack([joints, tips], axis=-2)

    # ----------------------------------------------------------------- rigid-body terms
    def _H(self, theta: Array) -> Array:
        d = theta[..., :, None] - theta[..., None, :]
        return self._derived["h"] * np.cos(d)

    def mass_matrix(self, q: ArrayLike) -> Array:
        """Inertia matrix ``M(q)`` (..., n, n), kg m^2."""
        T = self.T
        return T.T @ self._H(self.absolute_angles(q)) @ T

    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> Array:
        """Coriolis matrix ``C(q, q')`` (..., n, n) with ``dM/dt - 2C`` skew-symmetric."""
        T = self.T
        theta = self.absolute_angles(q)
        omega = np.asarray(qd, dtype=np.float64) @ T.T
        d = theta[..., :, None] - theta[..., None, :]
        C_theta = self._derived["h"] * np.sin(d) * omega[..., None, :]
        return T.T @ C_theta @ T

    def gravity_force(self, q: ArrayLike) -> Array:
        """``G(q) = dU_G/dq`` (..., n), N m."""
        theta = self.absolute_angles(q)
        return (self._derived["beta"] * np.cos(theta)) @ self.T

    def gravity_hessian(self, q: ArrayLike) -> Array:
        """``dG/dq`` (..., n, n), N m/rad."""
        theta = self.absolute_angles(q)
        T = self.T
        diag = -self._derived["beta"] * np.sin(theta)
        return np.einsum("ji,...j,jk->...ik", T, diag, T)

    def gravity_energy(self, q: ArrayLike) -> Array:
        """``U_G(q)`` (...), J (zero with every link horizontal)."""
        return np.sin(self.absolute_angles(q)) @ self._derived["beta"]

    # ----------------------------------------------------------------- elasticity
    def coupling_deltas(self, q: ArrayLike) -> Array:
        """Coupled-coordinate differences ``delta`` (..., E), rad."""
        return np.asarray(q, dtype=np.float64) @ self._derived["cc"].T - self._derived["crest"]

    def elastic_energy(self, q: ArrayLike) -> Array:
        """``U_K = U_joint + U_coupling`` (...), J."""
        q = np.asarray(q, dtype=np.float64)
        c = self._derived
        u = 0.5 * np.sum(c["kd"] * (q - c["qrest"]) ** 2, axis=-1)
        deltas = self.coupling_deltas(q)
        for i, e in enumerate(self.couplings):
            u = u + e.k * e.model.phi(deltas[..., i])
        return u

    def elastic_force(self, q: ArrayLike) -> Array:
        """``F_K(q) = dU_K/dq`` (..., n), N m."""
        q = np.asarray(q, dtype=np.float64)
        c = self._derived
        f = c["kd"] * (q - c["qrest"])
        deltas = self.coupling_deltas(q)
        for i, e in enumerate(self.couplings):
            f = f + (e.k * e.model.dphi(deltas[..., i]))[..., None] * c["cc"][i]
        return f

    def stiffness_hessian(self, q: ArrayLike) -> Array:
        """``K(q) = dF_K/dq`` (..., n, n), N m/rad."""
        q = np.asarray(q, dtype=np.float64)
        c = self._derived
        K = np.broadcast_to(np.diag(c["kd"]), q.shape + (self.n,)).copy()
        deltas = self.coupling_deltas(q)
        for i, e in enumerate(self.couplings):
            cv = c["cc"][i]
            K += (e.k * e.model.ddphi(deltas[..., i]))[..., None, None] * np.outer(cv, cv)
        return K

    def in_valid_range(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether every coupling element is inside its model's valid range (...)."""
        deltas = self.coupling_deltas(q)
        ok = np.ones(deltas.shape[:-1], dtype=bool)
        for i, e in enumerate(self.couplings):
            lo, hi = e.model.valid_range
            ok &= (deltas[..., i] > lo) & (deltas[..., i] < hi)
        return ok

    # ----------------------------------------------------------------- contact
    def wall_penetration(self, q: ArrayLike, qd: ArrayLike) -> tuple[Array, Array]:
        """Penetration (..., W) in m and its rate in m/s for every wall."""
        theta = self.absolute_angles(q)
        omega = np.asarray(qd, dtype=np.float64) @ self.T.T
        pen = np.zeros(theta.shape[:-1] + (len(self.walls),))
        rate = np.zeros_like(pen)
        for w, wall in enumerate(self.walls):
            pen[..., w] = wall.side * (theta[..., wall.link] - wall.angle) * wall.radius
            rate[..., w] = wall.side * omega[..., wall.link] * wall.radius
        return pen, rate

    def contact_force(self, q: ArrayLike, qd: ArrayLike) -> Array:
        """Normal force of every wall (..., W), N (>= 0)."""
        pen, rate = self.wall_penetration(q, qd)
        k = np.array([w.stiffness for w in self.walls])
        d = np.array([w.damping for w in self.walls])
        return np.where(pen > 0, np.maximum(k * pen + d * rate, 0.0), 0.0)

    def contact_generalized_force(self, q: ArrayLike, qd: ArrayLike) -> Array:
        """``J_c^T f_c`` (..., n), N m: what the walls do to the joints."""
        f = self.contact_force(q, qd)
        tau_theta = np.zeros(f.shape[:-1] + (self.n,))
        for w, wall in enumerate(self.walls):
            tau_theta[..., wall.link] -= wall.side * wall.radius * f[..., w]
        return tau_theta @ self.T

    # ----------------------------------------------------------------- energies and dynamics
    def kinetic_energy(self, q: ArrayLike, qd: ArrayLike) -> Array:
        """``1/2 q'^T M q'`` (...), J."""
        qd = np.asarray(qd, dtype=np.float64)
        return 0.5 * np.einsum("...i,...ij,...j->...", qd, self.mass_matrix(q), qd)

    def energy(self, q: ArrayLike, qd: ArrayLike) -> Array:
        """Total mechanical energy ``T + U_G + U_K`` plus the walls' contact potential (...), J."""
        pen, _ = self.wall_penetration(q, qd)
        k = np.array([w.stiffness for w in self.walls])
        u_wall = np.sum(0.5 * k * np.where(pen > 0, pen, 0.0) ** 2, axis=-1)
        return self.kinetic_energy(q, qd) + self.gravity_energy(q) + self.elastic_energy(q) + u_wall

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, u: ArrayLike) -> Array:
        """``q''`` (..., n) from paper eq. (dynamics) for the generalized input ``u`` (..., n)
        = ``A tau + tau_ext`` in N m. Locked joints get ``q'' = 0``."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        M = self.mass_matrix(q)
        rhs = (
            np.asarray(u, dtype=np.float64)
            - np.einsum("...ij,...j->...i", self.coriolis_matrix(q, qd), qd)
            - self.gravity_force(q)
            - self.elastic_force(q)
            - qd @ self.damping.T
            + self.contact_generalized_force(q, qd)
        )
        free = ~np.array(self.locked)
        qdd = np.zeros(np.broadcast_shapes(M.shape[:-1], rhs.shape))
        if free.any():
            Mf = M[..., free, :][..., :, free]
            qdd[..., free] = np.linalg.solve(Mf, rhs[..., free][..., None])[..., 0]
        return qdd

    # ----------------------------------------------------------------- integration
    def step(
        self,
        x: Array,
        u: Array,
        dt: float,
        substeps: int,
        *,
        parallel: bool = False,
        compiled: bool | None = None,
    ) -> None:
        """Advance states ``x`` (B, 2n) = (q, q') in place over ``dt`` s with ``substeps`` RK4
        steps, the generalized input ``u`` (B, n) in N m held constant.

        Compiled when every coupling model has a compiled form, else NumPy
        (:mod:`~softrigid.envs.dispatch` decides); ``compiled=False`` forces the NumPy path (the
        reference the kernel is tested against).
        """
        dispatch.integrate(self, x, u, dt, substeps, parallel=parallel, compiled=compiled)

    def diagnostics(self, x: Array, *, compiled: bool | None = None) -> tuple[Array, Array, Array]:
        """``(energy (B,), delta (B, E), contact force (B, W))`` of states ``x`` (B, 2n)."""
        return dispatch.diagnostics(self, x, compiled=compiled)

    # ----------------------------------------------------------------- NumPy forms
    def integrate_numpy(self, x: Array, u: Array, dt: float, substeps: int) -> None:
        """:meth:`step` in NumPy: RK4 on :meth:`forward_dynamics`, in place (with effects: RK4
        on the extended state, then the friction's stick-slip correction, each sub-step)."""
        n, h = self.n, dt / substeps
        if self.effects is not None:
            for _ in range(substeps):
                fsign, stuck = self._friction_phase(x, u)
                rates = functools.partial(self._xdot_effects, u=u, fsign=fsign, stuck=stuck)
                x[:] = _rk4_numpy(rates, x, h)
                self._friction_stop(x, fsign)
            return
        for _ in range(substeps):
            x[:] = _rk4_numpy(lambda s: self._xdot(s, u, n), x, h)

    def _effect_slices(self) -> tuple[slice, slice, slice, int]:
        fx, n = self.effects, self.n
        nz, nb = fx.n_maxwell, fx.n_backlash
        o = 2 * n
        return (
            slice(o, o + nz),
            slice(o + nz, o + nz + nb),
            slice(o + nz + nb, o + nz + 2 * nb),
            o + nz + 2 * nb,
        )

    def _gear_torque(self, phi: Array, phid: Array) -> tuple[Array, Array, Array]:
        """``(tau_g, engaged, dead-zone twist)`` (B, nb) of the gear trains: ``tau_g =
        k_g dz(phi) + c_g phi'`` while engaged (``|phi| > gap / 2``), else 0."""
        fx = self.effects
        hb = 0.5 * np.asarray(fx.gap)
        dz = np.where(phi > hb, phi - hb, np.where(phi < -hb, phi + hb, 0.0))
        engaged = (phi > hb) | (phi < -hb)
        tau_g = np.asarray(fx.gear_stiffness) * dz + np.where(
            engaged, np.asarray(fx.gear_damping) * phid, 0.0
        )
        return tau_g, engaged, dz

    def _xdot_effects(
        self, s: Array, u: Array, fsign: Array | None = None, stuck: Array | None = None
    ) -> Array:
        """Rates of the extended state ``s`` (B, state_dim) under the input ``u`` (B, n) (on a
        backlash joint, ``u`` drives the rotor), Coulomb friction against the directions
        ``fsign`` (B, nf), the friction joints ``stuck`` (B, nf) held; the NumPy twin of
        ``_kernels._fx_rates``."""
        fx, n = self.effects, self.n
        sz, sphi, sphid, sw = self._effect_slices()
        q, v = s[:, :n], s[:, n : 2 * n]
        ue = np.array(u, dtype=np.float64, copy=True)
        ue = np.broadcast_to(ue, q.shape).copy()
        rates = np.zeros_like(s)
        wdot = np.zeros(s.shape[0])
        if fx.n_maxwell:
            stretch = self.coupling_deltas(q) - s[:, sz]
            km = np.asarray(fx.maxwell_k)
            tau = np.asarray(fx.maxwell_tau)
            ue -= (km * stretch) @ self._derived["cc"]
            rates[:, sz] = stretch / tau
            wdot += np.sum(km * stretch * stretch / tau, axis=1)
        bj = list(fx.backlash_joints)
        if bj:
            phi, phid = s[:, sphi], s[:, sphid]
            tau_g, engaged, _ = self._gear_torque(phi, phid)
            ue[:, bj] += tau_g - np.broadcast_to(u, q.shape)[:, bj]
            wdot += np.sum(np.where(engaged, np.asarray(fx.gear_damping) * phid * phid, 0.0), 1)
        fj = list(fx.friction_joints)
        if fj:
            fv, fc = np.asarray(fx.viscous), np.asarray(fx.coulomb)
            sign = np.zeros((s.shape[0], len(fj))) if fsign is None else fsign
            ue[:, fj] -= fv * v[:, fj] + sign * fc
            wdot += np.sum(fv * v[:, fj] ** 2 + sign * fc * v[:, fj], axis=1)
        a = self.forward_dynamics(q, v, ue)
        if stuck is not None and stuck.any():
            a[:, fj] = np.where(stuck, 0.0, a[:, fj])  # held by stiction through the sub-step
        rates[:, :n] = v
        rates[:, n : 2 * n] = a
        if bj:
            rates[:, sphi] = phid
            rotor = (np.broadcast_to(u, q.shape)[:, bj] - tau_g) / np.asarray(fx.rotor_inertia)
            rates[:, sphid] = rotor - a[:, bj]
        rates[:, sw] = wdot
        return rates

    def _friction_phase(self, x: Array, u: Array) -> tuple[Array | None, Array | None]:
        """Each friction joint's state for the next sub-step from ``x`` (B, state_dim):
        ``(fsign, stuck)`` (B, nf) each; the NumPy twin of the kernel's (``_rk4_fx_one``): a
        joint at rest whose holding torque ``M_jj q_j''`` is within the break-away torque is
        stuck, else Coulomb friction opposes its velocity, or from rest the starting torque."""
        fx, n = self.effects, self.n
        fj = list(fx.friction_joints)
        if not fj:
            return None, None
        v0 = x[:, [n + j for j in fj]]
        fsign = np.sign(v0)
        stuck = np.zeros(v0.shape, dtype=bool)
        rest = v0 == 0.0
        if rest.any():
            # Joint by joint, as the kernel: a later joint sees the earlier ones' decisions.
            for k, j in enumerate(fj):
                rows = rest[:, k]
                if not rows.any():
                    continue
                a = self._xdot_effects(x[rows], u[rows], fsign[rows], stuck[rows])[:, n + j]
                M = np.diagonal(self.mass_matrix(x[rows, :n]), axis1=-2, axis2=-1)[:, j]
                hold = M * a
                held = np.abs(hold) <= fx.stiction[k]
                stuck[rows, k] = held
                fsign[rows, k] = np.where(held, 0.0, np.sign(hold))
        return fsign, stuck

    def _friction_stop(self, x: Array, fsign: Array | None) -> None:
        """After a sub-step: a friction joint whose velocity friction reversed ends it at rest
        (its kinetic energy ``1/2 M_jj v^2`` counted as dissipated; a rotor behind backlash keeps
        its own motion)."""
        fx, n = self.effects, self.n
        if fsign is None:
            return
        _, _, sphid, sw = self._effect_slices()
        for k, j in enumerate(fx.friction_joints):
            vj = x[:, n + j].copy()
            rev = fsign[:, k] * vj < 0.0
            if not rev.any():
                continue
            M = np.diagonal(self.mass_matrix(x[rev, :n]), axis1=-2, axis2=-1)[:, j]
            x[rev, sw] += 0.5 * M * vj[rev] ** 2
            if j in fx.backlash_joints:
                x[rev, sphid.start + fx.backlash_joints.index(j)] += vj[rev]
            x[rev, n + j] = 0.0

    def effect_energy(self, x: Array) -> Array:
        """Energy (B,) J stored by the effects in states ``x`` (B, state_dim): the Maxwell
        springs ``1/2 k_m (delta - z)^2``, the gear springs ``1/2 k_g dz(phi)^2`` and the rotors'
        kinetic energy ``1/2 J_r (q_j' + phi')^2``."""
        fx, n = self.effects, self.n
        if fx is None:
            return np.zeros(x.shape[0])
        sz, sphi, sphid, _ = self._effect_slices()
        e = np.zeros(x.shape[0])
        if fx.n_maxwell:
            stretch = self.coupling_deltas(x[:, :n]) - x[:, sz]
            e += 0.5 * np.sum(np.asarray(fx.maxwell_k) * stretch**2, axis=1)
        if fx.n_backlash:
            _, _, dz = self._gear_torque(x[:, sphi], x[:, sphid])
            e += 0.5 * np.sum(np.asarray(fx.gear_stiffness) * dz**2, axis=1)
            rotor = x[:, [n + j for j in fx.backlash_joints]] + x[:, sphid]
            e += 0.5 * np.sum(np.asarray(fx.rotor_inertia) * rotor**2, axis=1)
        return e

    def coupling_force(self, x: Array) -> Array:
        """The force (B, E) N m of each coupling element in states ``x`` (B, state_dim) along
        ``delta``: the elastic law's ``k phi'(delta)`` plus, with the viscoelastic effect, its
        Maxwell branch ``k_m (delta - z)`` (what a torque sensor between the links would read)."""
        deltas = self.coupling_deltas(x[:, : self.n])
        f = np.stack(
            [e.k * e.model.dphi(deltas[:, i]) for i, e in enumerate(self.couplings)], axis=1
        ).reshape(deltas.shape)
        fx = self.effects
        if fx is not None and fx.n_maxwell:
            sz = self._effect_slices()[0]
            f = f + np.asarray(fx.maxwell_k) * (deltas - x[:, sz])
        return f

    def dissipated_energy(self, x: Array) -> Array:
        """Energy (B,) J the effects have dissipated (friction, gear damping, the Maxwell
        dashpots) since the states ``x`` were set (0 without effects)."""
        if self.effects is None:
            return np.zeros(x.shape[0])
        return x[:, self.state_dim - 1].copy()

    def _xdot(self, s: Array, u: Array, n: int) -> Array:
        return np.concatenate([s[..., n:], self.forward_dynamics(s[..., :n], s[..., n:], u)], -1)

    def diagnostics_numpy(self, x: Array) -> tuple[Array, Array, Array]:
        """:meth:`diagnostics` in NumPy."""
        n = self.n
        q, qd = x[:, :n], x[:, n : 2 * n]
        energy = self.energy(q, qd)
        if self.effects is not None:
            energy = energy + self.effect_energy(x)
        return energy, self.coupling_deltas(q), self.contact_force(q, qd)


def path_matrix(parent: tuple[int, ...]) -> Array:
    """``T`` (n, n) with ``T[j, k] = 1`` when joint ``k`` is on the path from the base to link
    ``j``, so that the absolute link angles are ``theta = T q``."""
    n = len(parent)
    T = np.zeros((n, n))
    for j in range(n):
        k = j
        while k >= 0:
            T[j, k] = 1.0
            k = parent[k]
    return T


def _rk4_numpy(f, x: Array, h: float) -> Array:
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
