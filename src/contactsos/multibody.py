"""Models from URDF/SDFormat through Drake's MultibodyPlant (`from_multibody`).

The plant is converted to Drake's symbolic scalar type and evaluated at symbolic q, v: the
mass matrix H(q), C = the bias term (Coriolis) − the generalised gravity forces, B from the
actuators, the energy ½vᵀHv + U(q); each contact point's world position gives its gap
φ = n·p − d against a half-space (the ground by default) and its tangential coordinates
(J_f their Jacobian). Revolute joints and a planar joint's rotation are the declared angles
(their sin/cos become s, w exactly); a translation nothing depends on (the wheel's x) is
ignored as cyclic; a model that only moves in the x–z plane gets planar contacts.

Supported joints: prismatic, revolute, continuous, planar, weld. A floating base is a chain
of prismatic and revolute joints (massless links between them), as `examples/models/`
write it: Drake's quaternion floating joint and ball joints have v ≠ q̇, which the
contact conditions (§II) do not take."""

from __future__ import annotations

import os

import numpy as np
from pydrake.symbolic import Expression, Variable

from .errors import ModelError
from .model import Contact, ContactSystem
from .poly import as_expression

__all__ = ["from_multibody", "GROUND"]

GROUND = {"ground": ((0.0, 0.0, 1.0), 0.0)}     # half-space n·p ≥ d: the floor z ≥ 0
SUPPORTED = {"prismatic", "revolute", "planar", "weld"}


def _plant(source):
    """(plant, its SceneGraph or None): a finalised MultibodyPlant<double> from a plant, a
    file path or an XML string (parsed with a SceneGraph, for its collision geometry)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder
    if isinstance(source, MultibodyPlant):
        if not source.is_finalized():
            raise ModelError("from_multibody: finalise the plant first (plant.Finalize())")
        return source, None
    plant, scene_graph = AddMultibodyPlantSceneGraph(DiagramBuilder(), 0.0)
    parser = Parser(plant)
    text = os.fspath(source) if isinstance(source, os.PathLike) else source
    if not isinstance(text, str):
        raise ModelError(f"from_multibody: give a URDF/SDFormat file, its text, or a "
                         f"MultibodyPlant; got {type(source).__name__}")
    try:
        if text.lstrip().startswith("<"):
            parser.AddModelsFromString(text, "sdf" if "<sdf" in text else "urdf")
        else:
            if not os.path.isfile(text):
                raise ModelError(f"from_multibody: no file {text}")
            parser.AddModels(text)
    except ModelError:
        raise
    except Exception as exc:        # Drake's parser raises RuntimeError with its diagnosis
        raise ModelError(f"from_multibody: the model does not parse: {_first_line(exc)} — "
                         "fix the URDF/SDFormat (Drake's parser names the element)") from None
    plant.Finalize()
    return plant, scene_graph


def _first_line(exc) -> str:
    return " ".join(str(exc).split())[:300]


def _coordinates(plant):
    """(q names, angle names, joint of each coordinate): one coordinate per dof, named after
    its joint (a planar joint's three: <joint>_x, <joint>_y, <joint>)."""
    names, angles = [""] * plant.num_positions(), []
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        kind = joint.type_name()
        if joint.num_positions() == 0:
            continue
        if kind not in SUPPORTED:
            raise ModelError(
                f"from_multibody: joint {joint.name()!r} is {kind}: its velocities are not the "
                "derivatives of its positions, so it has no polynomial model here. Write a "
                "floating base as prismatic and revolute joints (massless links between "
                "them); supported: prismatic, revolute, continuous, planar, weld")
        start = joint.position_start()
        if joint.num_positions() != joint.num_velocities():
            raise ModelError(f"from_multibody: joint {joint.name()!r} has "
                             f"{joint.num_positions()} positions and {joint.num_velocities()} "
                             "velocities; only joints with v = q̇ are supported")
        if kind == "planar":
            names[start:start + 3] = [f"{joint.name()}_x", f"{joint.name()}_y", joint.name()]
            angles.append(joint.name())
        else:
            names[start] = joint.name()
            if kind == "revolute":
                angles.append(joint.name())
    if plant.num_positions() != plant.num_velocities():
        raise ModelError("from_multibody: the plant has a joint with v ≠ q̇ (a quaternion "
                         "floating base?); write it as prismatic and revolute joints")
    return names, angles


def _check_forces(plant) -> None:
    """Gravity is the only force element the model takes (ModelError naming another)."""
    from pydrake.multibody.tree import ForceElementIndex
    for k in range(plant.num_force_elements()):
        element = plant.get_force_element(ForceElementIndex(k))
        if type(element).__name__ != "UniformGravityFieldElement":
            raise ModelError(f"from_multibody: the force element {type(element).__name__} "
                             "has no polynomial model here; remove it and write the force "
                             "into C by hand (ContactSystem)")
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        damping = np.atleast_1d(joint.default_damping_vector()) if joint.num_velocities() else []
        if np.any(np.asarray(damping) != 0):
            raise ModelError(f"from_multibody: joint {joint.name()!r} has damping "
                             f"{list(damping)}; set it to 0 (damping is not modelled here)")


def _points(plant, contacts) -> list:
    """[(name, body, point in the body frame, μ or None)] from {name: (body name, (x, y,
    z))}."""
    if not isinstance(contacts, dict) or not contacts:
        raise ModelError("from_multibody: contacts= maps each contact's name to (body name, "
                         "(x, y, z) in the body frame), e.g. {'toe': ('foot', (0, 0, -0.1))}, "
                         "or is 'collision' (the corners of the collision boxes)")
    out = []
    for name, spec in contacts.items():
        try:
            body_name, point = spec
            point = np.asarray(point, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise ModelError(f"from_multibody: contact {name!r} must be (body name, (x, y, z)); "
                             f"got {spec!r}") from None
        if not plant.HasBodyNamed(body_name):
            raise ModelError(f"from_multibody: contact {name!r} is on body {body_name!r}, "
                             f"which the model does not have; its bodies: "
                             f"{_body_names(plant)}")
        out.append((name, plant.GetBodyByName(body_name), point, None))
    return out


def _collision_points(plant, scene_graph) -> list:
    """The corners of every collision box (a sphere of radius 0 is a point), in its body's
    frame, with the geometry's Coulomb friction when the file gives one."""
    from pydrake.geometry import Box, Sphere
    from pydrake.multibody.tree import BodyIndex
    if scene_graph is None:
        raise ModelError("from_multibody: contacts='collision' needs the model's file or "
                         "text (a plant passed alone carries no SceneGraph here)")
    inspector = scene_graph.model_inspector()
    out = []
    for i in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(i))
        for k, gid in enumerate(plant.GetCollisionGeometriesForBody(body)):
            shape, X_BG = inspector.GetShape(gid), inspector.GetPoseInFrame(gid)
            if isinstance(shape, Box):
                half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
                local = [half * (2 * np.array(s) - 1) for s in np.ndindex(2, 2, 2)]
            elif isinstance(shape, Sphere) and shape.radius() == 0:
                local = [np.zeros(3)]
            else:
                raise ModelError(
                    f"from_multibody: collision geometry {inspector.GetName(gid)!r} of body "
                    f"{body.name()!r} is a {type(shape).__name__}; collision contacts are the "
                    "corners of boxes (or spheres of radius 0): give contacts= points instead")
            mu = _friction(inspector, gid)
            for c, p in enumerate(local):
                out.append((f"{body.name()}_{k}_{c}" if len(local) > 1 else
                            f"{body.name()}_{k}", body, X_BG.multiply(p), mu))
    if not out:
        raise ModelError("from_multibody: contacts='collision' but the model has no "
                         "collision geometry; add <collision> boxes or give contacts= points")
    return out


def _friction(inspector, gid) -> float | None:
    props = inspector.GetProximityProperties(gid)
    if props is None or not props.HasProperty("material", "coulomb_friction"):
        return None
    return float(props.GetProperty("material", "coulomb_friction").static_friction())


def _body_names(plant) -> list:
    from pydrake.multibody.tree import BodyIndex
    return sorted({plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())})


def _tangents(normal) -> np.ndarray:
    """Two unit vectors spanning the plane orthogonal to `normal` (x and y for the floor)."""
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    seed = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = seed - n * (seed @ n)
    t1 /= np.linalg.norm(t1)
    return np.array([t1, np.cross(n, t1)])


def from_multibody(source, contacts, *, mu=None, planes=None, rest=None, mirror=(),
                   ignore=None, name=None, parameters=None, shapes=None) -> ContactSystem:
    """A ContactSystem from a URDF/SDFormat file or text, or a finalised MultibodyPlant.

    contacts: {name: (body name, (x, y, z) in the body frame)} — the points that touch —
              or "collision": the corners of the model's collision boxes (spheres of
              radius 0 as points), named <body>_<geometry>_<corner>.
    mu:       Coulomb friction, one number or {contact name: μ}; default the collision
              geometry's coulomb_friction where the file gives one, else 0.
    planes:   {name: ((n_x, n_y, n_z), d)}: half-spaces n·p ≥ d each contact point must stay
              in (default `GROUND`, the floor z ≥ 0); a contact per (point, plane), named
              "<point>" for one plane and "<point>@<plane>" for several.
    rest:     {coordinate name: value} (others 0); a coordinate named in none of them along
              gravity is lowered until the lowest contact touches.
    mirror:   coordinate names that flip under a reflection mapping the model to itself.
    ignore:   cyclic coordinates to drop (default: the translations nothing depends on).
    Coordinates are named after their joints, velocities <name>d, inputs after the
    actuators."""
    plant, scene_graph = _plant(source)
    names, angle_names = _coordinates(plant)
    _check_forces(plant)
    points = (_collision_points(plant, scene_graph) if contacts == "collision"
              else _points(plant, contacts))
    sym = plant.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    q = [Variable(n) for n in names]
    v = [Variable(f"{n}d") for n in names]
    sym.SetPositions(ctx, np.array(q, dtype=object))
    sym.SetVelocities(ctx, np.array(v, dtype=object))
    H = sym.CalcMassMatrix(ctx)
    with np.errstate(invalid="ignore"):   # object arrays of Expressions: no float flags
        C = sym.CalcBiasTerm(ctx) - sym.CalcGravityGeneralizedForces(ctx)
        kinetic = 0.5 * (np.array(v) @ H @ np.array(v))
    energy = kinetic + sym.CalcPotentialEnergy(ctx)
    world = sym.world_frame()
    positions = {pname: sym.CalcPointsPositions(ctx, sym.get_body(body.index()).body_frame(),
                                                point.reshape(3, 1), world)[:, 0]
                 for pname, body, point, _ in points}
    planar = _is_planar(positions)
    if planar:
        positions = _distinct(positions)
    frictions = {pname: (mu.get(pname, 0.0) if isinstance(mu, dict) else
                         mu if mu is not None else file_mu if file_mu is not None else 0.0)
                 for pname, _, _, file_mu in points}
    cs = _contacts(positions, planes or GROUND, frictions, planar)
    by_name = dict(zip(names, q))
    angles = [by_name[n] for n in angle_names]
    B, u = _actuation(plant)
    return ContactSystem(
        q, v, H, C, cs, B=B, u=u, angles=angles,
        ignore=_ignored(q, angles, H, C, cs, ignore, by_name),
        equilibrium=_rest(q, positions, cs, rest, by_name),
        energy=energy, name=name or _model_name(plant), parameters=parameters,
        shapes=shapes, mirror=[_named(by_name, n, "mirror") for n in mirror])


def _model_name(plant) -> str:
    """The last model instance added (the robot; 0 and 1 are Drake's world and default)."""
    from pydrake.multibody.tree import ModelInstanceIndex
    return plant.GetModelInstanceName(ModelInstanceIndex(plant.num_model_instances() - 1))


def _named(by_name, n, what):
    if n not in by_name:
        raise ModelError(f"from_multibody: {what} names {n!r}; the coordinates are "
                         f"{list(by_name)}")
    return by_name[n]


def _is_planar(positions) -> bool:
    """Every contact point keeps its y: the model moves in the x–z plane."""
    return all(as_expression(p[1]).GetVariables().size() == 0 for p in positions.values())


def _distinct(positions) -> dict:
    """A planar model's points with distinct x–z motion (a box's front and back corners
    move alike): the first of each."""
    out, seen = {}, []
    for name, p in positions.items():
        key = (str(p[0]), str(p[2]))
        if key not in seen:
            seen.append(key)
            out[name] = p
    return out


def _contacts(positions, planes, frictions, planar) -> list:
    """A Contact per (point, half-space): φ = n·p − d, tangents t·p (planar: the one in the
    x–z plane)."""
    out = []
    for plane, (normal, offset) in planes.items():
        n = np.asarray(normal, dtype=float)
        n = n / np.linalg.norm(n)
        T = _tangents(n)
        if planar:
            T = T[[int(np.argmax(np.abs(T[:, 1]) < 0.5))]]
            if abs(T[0, 1]) > 1e-12:
                raise ModelError(f"from_multibody: plane {plane!r} is not perpendicular to "
                                 "the x–z plane the model moves in")
        for pname, p in positions.items():
            cname = pname if len(planes) == 1 else f"{pname}@{plane}"
            friction = frictions[pname]
            out.append(Contact(phi=_dot(n, p) - float(offset),
                               tangent=_dot(T[0], p) if planar else [_dot(t, p) for t in T],
                               mu=friction, name=cname))
    return out


def _dot(a, p) -> Expression:
    total = Expression(0.0)
    for ai, pi in zip(a, p):
        if ai != 0.0:
            total += float(ai) * pi
    return total


def _actuation(plant):
    """(B, u): the actuation matrix and an input per actuator (None, None without)."""
    if plant.num_actuators() == 0:
        return None, None
    B = plant.MakeActuationMatrix()
    u = [Variable(plant.get_joint_actuator(a).name()) for a in plant.GetJointActuatorIndices()]
    return B.tolist(), u


def _ignored(q, angles, H, C, contacts, ignore, by_name) -> list:
    """The given cyclic coordinates, or the translations no H, C, φ or J_f entry depends on."""
    if ignore is not None:
        return [_named(by_name, n, "ignore") for n in ignore]
    angle_ids = {a.get_id() for a in angles}
    return [x for x in q if x.get_id() not in angle_ids and not _enters(x, H, C, contacts)]


def _enters(x, H, C, contacts) -> bool:
    """x appears in H, C, a gap, or a tangent's Jacobian (a tangent may be x + … itself)."""
    for e in list(np.ravel(H)) + list(C) + [c.phi for c in contacts]:
        if x in as_expression(e).GetVariables():
            return True
    for c in contacts:
        for t in np.atleast_1d(np.asarray(c.tangent, dtype=object)):
            t = as_expression(t)
            if any(x in t.Differentiate(y).GetVariables() for y in t.GetVariables()):
                return True
    return False


def _rest(q, positions, contacts, rest, by_name) -> dict:
    """The rest: `rest` (others 0), with the coordinate along gravity that no one set
    shifted so that the lowest contact touches."""
    values = {x: 0.0 for x in q}
    for n, val in (rest or {}).items():
        values[_named(by_name, n, "rest")] = float(val)
    env = {x: val for x, val in values.items()}
    gaps = np.array([as_expression(c.phi).Evaluate(env) for c in contacts])
    for x in q:
        if (rest and x.get_name() in rest) or not contacts:
            continue
        slopes = [as_expression(c.phi).Differentiate(x) for c in contacts]
        if all(s.GetVariables().size() == 0 and s.Evaluate() == 1.0 for s in slopes):
            values[x] -= float(gaps.min())      # the height: every gap is x + …
            break
    return values
