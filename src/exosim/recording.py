"""Rerun recordings of episodes: every signal on one timeline, the 3D arm, events, a layout.

A recording (`.rrd`, open it with `rerun FILE.rrd`) holds, on the timeline `sim_time` (integer
nanoseconds, one row per 1 ms tick):

  /signals/q                      measured joint angle, rad
  /signals/q_reference            the exercise's reference theta_r, rad
  /signals/q_desired              the admittance output theta_d, rad
  /signals/position_error         theta_d - theta, rad
  /signals/tau_human_applied      human torque applied to the joints (qfrc_applied), Nm
  /signals/tau_human_estimated    the ESO's estimate tau_hat, Nm
  /signals/tau_control            total motor torque, Nm
  /signals/tau_pd                 PD part Kp e + Kd e', Nm
  /signals/tau_impedance          impedance part, Nm
  /signals/tau_gravity            gravity compensator tau_G, Nm
  /signals/impedance_damping      D in use (D_hat for HAIPC), Nm s/rad
  /signals/impedance_stiffness    K in use (K_hat for HAIPC), Nm/rad
  /signals/switch_state           HIPC_SW: 1 in the impedance phase, 0 in the admittance phase
  /signals/tau_strap              the torque the cuffs deliver at the exoskeleton's joints, Nm
  /signals/tau_interaction        the straps' torque less the nominal arm's weight the controller's
                                  model carries: what tau_human_estimated should find, Nm
  /signals/q_human                the human's own joint angles (the controller's in a lumped arm), rad
  /signals/cuff_force             per cuff, the magnitude of the force its strap transmits, N
  /signals/cuff_parasitic_force   per cuff, its component along the segment (misalignment's), N

each a multi-series entity with one series per joint, named after the joint (units: the list above,
also stored in the recording at /run/units). /events holds text entries (exercise phases, torque
saturation, divergence); /run/parameters and /run/metrics the episode's configuration and results.
/arm is the arm built from the loaded model's own geoms, its body poses at 100 Hz, so a swapped-in
model shows itself (a coupled model: the human arm beside the exoskeleton, the cuffs, and each
cuff's force as an arrow, /arm/cuff_forces, 5 mm per N). A default layout (the 3D arm beside time-series panels arranged like the
paper's figures) is saved into the file.

Everything is sent by columns (one call per entity), so a 20 s episode records in milliseconds.
The recording id is derived from the episode, so the same run gives the same id and data; the file
is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import uuid

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from exosim.simulate import BatchResult, Episode

APP_ID = "exosim"
TIMELINE = "sim_time"
POSE_EVERY_TICKS = 10  # 100 Hz body poses

SIGNALS = {  # entity -> (trace key or derived, unit)
    "q": ("q", "rad"),
    "q_reference": ("q_reference", "rad"),
    "q_desired": ("q_desired", "rad"),
    "position_error": (None, "rad"),
    "tau_human_applied": ("tau_human", "Nm"),
    "tau_human_estimated": ("tau_hat", "Nm"),
    "tau_control": ("tau", "Nm"),
    "tau_pd": ("tau_pd", "Nm"),
    "tau_impedance": ("tau_impedance", "Nm"),
    "tau_gravity": ("tau_gravity", "Nm"),
    "impedance_damping": ("damping", "Nm s/rad"),
    "impedance_stiffness": ("stiffness", "Nm/rad"),
    "switch_state": ("switch_state", "1 = impedance phase"),
    "tau_strap": ("tau_strap", "Nm"),
    "tau_interaction": ("tau_interaction", "Nm"),
    "q_human": ("q_human", "rad"),
}
_NAMESPACE = uuid.UUID("6d1f6e58-2b8f-4c1e-9a43-5e0c8f2a7b10")


def recording_id(episode: Episode) -> str:
    """A deterministic id: the same episode (name, model, parameters) gives the same id."""
    key = json.dumps([episode.name, str(episode.arm.path), _jsonable(dataclasses.asdict(episode.controller)),
                      _jsonable(dataclasses.asdict(episode.scenario))], sort_keys=True)
    return str(uuid.uuid5(_NAMESPACE, key))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "value") and not isinstance(obj, (int, float)):
        return obj.value
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj


def _rgba(model, g):
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return (np.clip(rgba, 0, 1) * 255).astype(np.uint8)


def _geom_archetype(model, g):
    """The Rerun shape of geom g in its own frame, or None for unsupported kinds (planes, hfields)."""
    t = mujoco.mjtGeom(model.geom_type[g])
    size = model.geom_size[g]
    color = [_rgba(model, g)]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=color)
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color)
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color)
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode="solid")
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode="solid")
    if t == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
        f0, nf = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
        return rr.Mesh3D(vertex_positions=model.mesh_vert[v0:v0 + nv], triangle_indices=model.mesh_face[f0:f0 + nf],
                         albedo_factor=color[0])
    return None


def body_entity(model, b) -> str:
    return f"/arm/{mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f'body{b}'}"


def body_poses(model: mujoco.MjModel, qpos: np.ndarray):
    """World poses of every body and site for full joint positions qpos (nframe, nq): xpos
    (nframe, nbody, 3), xquat (nframe, nbody, 4, w-x-y-z), site_xpos (nframe, nsite, 3) and
    site_xmat (nframe, nsite, 3, 3), from MuJoCo's own kinematics."""
    d = mujoco.MjData(model)
    n = len(qpos)
    xpos, xquat = np.empty((n, model.nbody, 3)), np.empty((n, model.nbody, 4))
    site_xpos, site_xmat = np.empty((n, model.nsite, 3)), np.empty((n, model.nsite, 3, 3))
    for f, qf in enumerate(qpos):
        d.qpos[:] = qf[:model.nq]
        mujoco.mj_kinematics(model, d)
        xpos[f], xquat[f] = d.xpos, d.xquat
        site_xpos[f], site_xmat[f] = d.site_xpos, d.site_xmat.reshape(-1, 3, 3)
    return xpos, xquat, site_xpos, site_xmat


def blueprint(joint_names) -> rrb.Blueprint:
    """The 3D arm beside time-series panels arranged like the paper's Figures 5-10."""
    def ts(name, *entities):
        return rrb.TimeSeriesView(name=name, origin="/signals", contents=[f"/signals/{e}" for e in entities])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(rrb.Spatial3DView(name="arm", origin="/arm"),
                         rrb.TextLogView(name="events", origin="/events"),
                         rrb.TextDocumentView(name="run", origin="/run"), row_shares=[3, 1, 1]),
            rrb.Grid(
                ts("angles (Fig. 5/11), rad", "q", "q_reference", "q_desired"),
                ts("position error (Fig. 6/12), rad", "position_error"),
                ts("human torque (Fig. 7/13), Nm", "tau_human_applied", "tau_human_estimated", "tau_interaction"),
                ts("control torque (Fig. 9/15), Nm", "tau_control", "tau_pd", "tau_impedance", "tau_gravity"),
                ts("impedance D (Fig. 10a/16a), Nm s/rad", "impedance_damping"),
                ts("impedance K (Fig. 10b/16b), Nm/rad", "impedance_stiffness"),
                grid_columns=2),
            column_shares=[2, 3]),
        collapse_panels=True)


def _events(result: BatchResult, i: int, valid: int, limits: np.ndarray):
    """(tick, text, level) of the episode's phases, saturations and divergence."""
    tr = result.traces
    events = [(0, f"start: {result.names[i]}", "INFO")]
    human = tr["tau_human"][i][:valid]
    active = np.any(human != 0, axis=1).astype(int)
    for k in np.flatnonzero(np.diff(active)) + 1:
        if active[k]:
            events.append((int(k), "active mode: human applies " + ", ".join(
                f"{j} {v:g} Nm" for j, v in zip(result.joint_names, human[k])), "INFO"))
        else:
            events.append((int(k), "passive mode: human torque off", "INFO"))
    tau = tr["tau"][i][:valid]
    at_limit = (tau <= limits[:, 0]) | (tau >= limits[:, 1])
    for j, joint in enumerate(result.joint_names):
        hits = np.flatnonzero(at_limit[:, j])
        if hits.size:
            events.append((int(hits[0]), f"torque saturation at {joint}: {hits.size} ticks at the motor limit "
                           f"[{limits[j, 0]:g}, {limits[j, 1]:g}] Nm", "WARN"))
    if result.diverged[i]:
        events.append((valid, f"DIVERGED: {result.diverged_reason[i]}", "ERROR"))
    if result.safety_stop[i]:
        k = int(round(result.safety_stop_time_s[i] / result.dt))
        events.append((k, f"SAFETY STOP: {result.safety_stop_reason[i]}; the motors hold the arm where it "
                          "stopped (a compliant position hold)", "ERROR"))
    return events


def write_recording(result: BatchResult, i: int, episode: Episode, path: pathlib.Path) -> pathlib.Path:
    """Write episode i of a recorded batch to `path` (atomically). Returns the path."""
    if result.traces is None:
        raise ValueError("recordings need a batch run with record=True")
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    model = episode.arm.model
    joints = list(result.joint_names)
    tr = result.traces
    valid = result.nstep
    if result.diverged[i]:
        valid = int(round(result.diverged_time_s[i] / result.dt))
    valid = min(valid, int(np.sum(~np.isnan(tr["q"][i][:, 0]))))
    ticks = np.arange(valid, dtype=np.int64)
    ns_per_tick = int(round(result.dt * 1e9))

    def times(k):
        return [rr.TimeColumn(TIMELINE, duration=(np.asarray(k, dtype=np.int64) * ns_per_tick).astype("timedelta64[ns]"))]

    rec = rr.RecordingStream(APP_ID, recording_id=recording_id(episode))
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(tmp), default_blueprint=blueprint(joints))

    units = "\n".join(f"* `/signals/{name}`: {unit}" for name, (_, unit) in SIGNALS.items())
    rec.log("/run/units", rr.TextDocument(f"# Units\nOne series per joint ({', '.join(joints)}).\n\n{units}",
                                          media_type="text/markdown"), static=True)
    params = {"episode": result.names[i], "model": str(episode.arm.path),
              "safety": _jsonable(dataclasses.asdict(episode.safety)),
              "controller": _jsonable(dataclasses.asdict(episode.controller)),
              "scenario": _jsonable(dataclasses.asdict(episode.scenario))}
    metrics = {k: dict(zip(joints, map(float, v[i]))) for k, v in result.metrics.items()}
    metrics["diverged"] = bool(result.diverged[i])
    metrics["diverged_time_s"] = None if not result.diverged[i] else float(result.diverged_time_s[i])
    metrics["diverged_reason"] = result.diverged_reason[i] or None
    metrics["safety_stop"] = bool(result.safety_stop[i])
    metrics["safety_stop_time_s"] = None if not result.safety_stop[i] else float(result.safety_stop_time_s[i])
    metrics["safety_stop_reason"] = result.safety_stop_reason[i] or None
    rec.log("/run/parameters", rr.TextDocument("```json\n" + json.dumps(params, indent=2) + "\n```",
                                               media_type="text/markdown"), static=True)
    rec.log("/run/metrics", rr.TextDocument("```json\n" + json.dumps(metrics, indent=2) + "\n```",
                                            media_type="text/markdown"), static=True)

    for name, (key, _) in SIGNALS.items():
        values = tr["q_desired"][i][:valid] - tr["q"][i][:valid] if key is None else tr[key][i][:valid]
        entity = f"/signals/{name}"
        rec.log(entity, rr.SeriesLines(names=joints), static=True)
        rec.send_columns(entity, indexes=times(ticks), columns=rr.Scalars.columns(scalars=values))

    ev = sorted(_events(result, i, valid, episode.arm.torque_limits), key=lambda e: e[0])
    rec.send_columns("/events", indexes=times([e[0] for e in ev]),
                     columns=rr.TextLog.columns(text=[e[1] for e in ev], level=[e[2] for e in ev]))

    # the arm: static geoms under their (flat) body entities, body poses at 100 Hz
    for g in range(model.ngeom):
        shape = _geom_archetype(model, g)
        if shape is None:
            continue
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        entity = f"{body_entity(model, model.geom_bodyid[g])}/{gname}"
        rec.log(entity, rr.Transform3D(translation=model.geom_pos[g], quaternion=model.geom_quat[g][[1, 2, 3, 0]]),
                static=True)
        rec.log(entity, shape, static=True)
    frames = ticks[::POSE_EVERY_TICKS]
    if result.qpos_traces is not None and result.qpos_traces.shape[2] >= model.nq:
        qpos = result.qpos_traces[i][frames][:, :model.nq]
    else:
        qpos = np.tile(model.qpos0, (len(frames), 1))
        qpos[:, episode.arm.joints.qpos] = tr["q"][i][frames]
    xpos, xquat, site_xpos, site_xmat = body_poses(model, qpos)
    for b in range(1, model.nbody):
        rec.send_columns(body_entity(model, b), indexes=times(frames),
                         columns=rr.Transform3D.columns(translation=xpos[:, b], quaternion=xquat[:, b][:, [1, 2, 3, 0]]))
    cuffs = episode.arm.cuffs
    if cuffs and result.cuff_traces is not None:
        force = result.cuff_traces[i][:valid, :len(cuffs), :3]
        names = [c.name for c in cuffs]
        for entity, values in (("/signals/cuff_force", np.linalg.norm(force, axis=2)),
                               ("/signals/cuff_parasitic_force", np.abs(force[..., 0]))):
            rec.log(entity, rr.SeriesLines(names=names), static=True)
            rec.send_columns(entity, indexes=times(ticks), columns=rr.Scalars.columns(scalars=values))
        # the force each strap transmits, as arrows at the cuffs (world frame), 5 mm per N
        sites = [c.site for c in cuffs]
        origins = site_xpos[:, sites]
        vectors = 0.005 * np.einsum("fcij,fcj->fci", site_xmat[:, sites], force[frames])
        rec.send_columns("/arm/cuff_forces", indexes=times(frames),
                         columns=rr.Arrows3D.columns(origins=origins.reshape(-1, 3), vectors=vectors.reshape(-1, 3))
                         .partition([len(cuffs)] * len(frames)))
    rec.flush()
    rec.disconnect()
    tmp.replace(path)
    return path
