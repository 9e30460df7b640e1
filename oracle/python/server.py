#!/usr/bin/env python3
"""MuJoCo oracle for mxt's tests.

A long-lived process: it reads one JSON request per line on stdin and writes
one JSON response per line on stdout, in order. Every response is an object
with "ok": true and the result, or "ok": false and "error" (a message). A bad
request never ends the process; end of input does.

Numbers: arrays are returned as {"shape": [...], "data": [flat, row-major]};
integers come back as floats; non-finite values are the strings "NaN",
"Infinity" and "-Infinity" (JSON has no literal for them).

Requests ("cmd" selects one; "id", when given, is echoed back as "request_id"):
  version                                   -> {"version"}
  functions                                 -> {"functions": allowed mj_* calls}
  load        {"xml"} or {"path"}           -> {"handle", "sizes": {nq, nv, nu, ...}}
  free        {"handle"}
  model       {"handle", "fields": [names]} -> {"fields": {name: array}}; "opt.timestep" style paths work
  data        {"handle", "fields": [names]} -> {"fields": {name: array}}
  set         {"handle", "fields": {name: values}}   data fields from SETTABLE_DATA
  set_model   {"handle", "fields": {name: values}}   numeric model arrays, same size
  set_option  {"handle", "fields": {name: value}, "disable": [flag], "enable": [flag]}
  call        {"handle", "fn", "n"=1, "args"={}, "data"=[names]}  -> {"result"?, "fields"?}
  reset       {"handle", "key"=null}
  full_m      {"handle"}                    -> {"shape": [nv, nv], "data"}
  contacts    {"handle"}                    -> {"ncon", "contacts": [...]}
  efc         {"handle"}                    -> {"nefc", "ne", "nf", "nl", "nv", "fields": {efc_*: list}, "efc_J": dense}
  names       {"handle", "obj"}             -> {"names": [...]}  (obj: body, joint, geom, site, actuator, ...)
  name2id     {"handle", "obj", "name"}     -> {"id"} (-1 when absent)
  warnings    {"handle"}                    -> {"warnings": {mjWARN_*: number}}
  solver      {"handle"}                    -> {"nisland", "niter": [per island], "stats": {improvement, gradient,
                                               lineslope, nactive, nchange, neval, nupdate: [island 0's iterations]}}
"""

import json
import os
import sys
import traceback

import numpy as np

# C code inside MuJoCo may print to stdout; keep the protocol on a private
# copy of the original stdout and send fd 1 to stderr.
_PROTOCOL = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
os.dup2(2, 1)

import mujoco  # noqa: E402  (after the fd swap, on purpose)

SIZE_FIELDS = [
    "nq", "nv", "nu", "na", "nbody", "ngeom", "njnt", "nsite", "nmocap",
    "ntendon", "nsensor", "neq", "nkey", "nM", "nexclude", "npair",
]

SETTABLE_DATA = {
    "qpos", "qvel", "ctrl", "act", "qacc", "qacc_warmstart", "xfrc_applied",
    "qfrc_applied", "mocap_pos", "mocap_quat", "time",
}

# (m, d) functions the oracle may call; those missing from the installed
# MuJoCo are dropped at start.
_CANDIDATES = [
    "mj_forward", "mj_step", "mj_step1", "mj_step2", "mj_inverse",
    "mj_fwdPosition", "mj_fwdVelocity", "mj_fwdActuation", "mj_fwdAcceleration",
    "mj_fwdConstraint", "mj_fwdKinematics",
    "mj_kinematics", "mj_comPos", "mj_camlight", "mj_flex", "mj_tendon", "mj_transmission",
    "mj_crb", "mj_makeM", "mj_factorM", "mj_comVel", "mj_passive", "mj_subtreeVel",
    "mj_rne", "mj_rnePostConstraint",
    "mj_collision", "mj_makeConstraint", "mj_island", "mj_projectConstraint",
    "mj_referenceConstraint",
    "mj_Euler", "mj_RungeKutta", "mj_implicit",
    "mj_sensorPos", "mj_sensorVel", "mj_sensorAcc", "mj_energyPos", "mj_energyVel",
    "mj_checkPos", "mj_checkVel", "mj_checkAcc",
    "mj_invPosition", "mj_invVelocity", "mj_invConstraint",
    "mj_setConst",
]
FUNCTIONS = [f for f in _CANDIDATES if hasattr(mujoco, f)]

OBJ_COUNTS = {
    "body": "nbody", "joint": "njnt", "geom": "ngeom", "site": "nsite", "camera": "ncam",
    "light": "nlight", "mesh": "nmesh", "hfield": "nhfield", "texture": "ntex",
    "material": "nmat", "pair": "npair", "exclude": "nexclude", "equality": "neq",
    "tendon": "ntendon", "actuator": "nu", "sensor": "nsensor", "numeric": "nnumeric",
    "text": "ntext", "tuple": "ntuple", "key": "nkey", "skin": "nskin", "flex": "nflex",
}
OBJ_ENUM = {"joint": "JOINT", "key": "KEY", "camera": "CAMERA"}


class RequestError(Exception):
    """A request the oracle cannot serve; becomes an error response."""


def encode_array(value):
    """Any numeric value -> {"shape", "data"} with non-finite values as strings."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RequestError(f"value of type {type(value).__name__} is not numeric: {e}")
    flat = arr.ravel()
    data = flat.tolist()
    if not np.isfinite(flat).all():
        data = [x if np.isfinite(x) else ("NaN" if np.isnan(x) else ("Infinity" if x > 0 else "-Infinity"))
                for x in data]
    return {"shape": list(arr.shape), "data": data}


def lookup(root, path, what):
    obj = root
    for part in path.split("."):
        if part.startswith("_") or not hasattr(obj, part):
            raise RequestError(f"{what} has no field '{path}'")
        obj = getattr(obj, part)
    if callable(obj):
        raise RequestError(f"{what} field '{path}' is a method, not a field")
    return obj


def as_float_array(values, name):
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise RequestError(f"values for '{name}' are not numbers: {e}")


def assign(target, values, name):
    """Copy values into a numpy array of the same number of elements."""
    src = as_float_array(values, name).ravel()
    if src.size != target.size:
        raise RequestError(f"'{name}' has {target.size} elements, got {src.size}")
    target[...] = src.reshape(target.shape)


class Entry:
    def __init__(self, model):
        self.m = model
        self.d = mujoco.MjData(model)


class Oracle:
    def __init__(self):
        self.entries = {}
        self.next_handle = 0

    def entry(self, req):
        h = req.get("handle")
        if h not in self.entries:
            raise RequestError(f"unknown model handle {h!r}")
        return self.entries[h]

    def sizes(self, m):
        return {k: int(getattr(m, k)) for k in SIZE_FIELDS if hasattr(m, k)}

    # -- requests ---------------------------------------------------------

    def cmd_version(self, req):
        return {"version": mujoco.__version__, "lib": mujoco.mj_versionString()}

    def cmd_functions(self, req):
        return {"functions": FUNCTIONS}

    def cmd_load(self, req):
        try:
            if "xml" in req:
                m = mujoco.MjModel.from_xml_string(req["xml"])
            elif "path" in req:
                m = mujoco.MjModel.from_xml_path(req["path"])
            else:
                raise RequestError("load needs 'xml' or 'path'")
        except ValueError as e:
            raise RequestError(f"MuJoCo could not load the model: {e}")
        h = self.next_handle
        self.next_handle += 1
        self.entries[h] = Entry(m)
        return {"handle": h, "sizes": self.sizes(m)}

    def cmd_free(self, req):
        self.entry(req)
        del self.entries[req["handle"]]
        return {}

    def cmd_model(self, req):
        e = self.entry(req)
        return {"fields": {n: encode_array(lookup(e.m, n, "MjModel")) for n in req.get("fields", [])}}

    def cmd_data(self, req):
        e = self.entry(req)
        return {"fields": {n: encode_array(lookup(e.d, n, "MjData")) for n in req.get("fields", [])}}

    def cmd_set(self, req):
        e = self.entry(req)
        for name, values in req.get("fields", {}).items():
            if name not in SETTABLE_DATA:
                raise RequestError(f"data field '{name}' is not settable (settable: {sorted(SETTABLE_DATA)})")
            if name == "time":
                e.d.time = float(as_float_array(values, name).ravel()[0])
            else:
                assign(getattr(e.d, name), values, name)
        return {}

    def cmd_set_model(self, req):
        e = self.entry(req)
        for name, values in req.get("fields", {}).items():
            target = lookup(e.m, name, "MjModel")
            if not isinstance(target, np.ndarray):
                raise RequestError(f"model field '{name}' is not an array (options: use set_option)")
            assign(target, values, name)
        return {}

    def cmd_set_option(self, req):
        e = self.entry(req)
        opt = e.m.opt
        for name, value in req.get("fields", {}).items():
            key = name[4:] if name.startswith("opt.") else name
            current = lookup(opt, key, "MjOption")
            if isinstance(current, np.ndarray):
                assign(current, value, name)
            elif isinstance(current, bool):
                setattr(opt, key, bool(value))
            elif isinstance(current, int):
                if float(value) != int(value):
                    raise RequestError(f"option '{key}' is an integer, got {value}")
                setattr(opt, key, int(value))
            else:
                setattr(opt, key, float(value))
        for flag in req.get("disable", []):
            opt.disableflags |= int(flag_bit(mujoco.mjtDisableBit, "mjDSBL_", flag))
        for flag in req.get("enable", []):
            opt.enableflags |= int(flag_bit(mujoco.mjtEnableBit, "mjENBL_", flag))
        return {}

    def cmd_call(self, req):
        e = self.entry(req)
        fn = req.get("fn")
        if fn not in FUNCTIONS:
            raise RequestError(f"function {fn!r} is not allowed (allowed: {', '.join(FUNCTIONS)})")
        n = int(req.get("n", 1))
        if n < 0:
            raise RequestError(f"n must be >= 0, got {n}")
        args = req.get("args", {})
        f = getattr(mujoco, fn)
        out = {}
        for _ in range(n):
            if fn == "mj_rne":
                result = np.zeros(e.m.nv)
                f(e.m, e.d, int(args.get("flg_acc", 1)), result)
                out["result"] = encode_array(result)
            elif fn == "mj_RungeKutta":
                f(e.m, e.d, int(args.get("N", 4)))
            else:
                f(e.m, e.d)
        if "data" in req:
            out["fields"] = {name: encode_array(lookup(e.d, name, "MjData")) for name in req["data"]}
        return out

    def cmd_reset(self, req):
        e = self.entry(req)
        key = req.get("key")
        if key is None:
            mujoco.mj_resetData(e.m, e.d)
        else:
            if not 0 <= int(key) < e.m.nkey:
                raise RequestError(f"keyframe {key} out of range (nkey = {e.m.nkey})")
            mujoco.mj_resetDataKeyframe(e.m, e.d, int(key))
        return {}

    def cmd_full_m(self, req):
        e = self.entry(req)
        dst = np.zeros((e.m.nv, e.m.nv))
        mujoco.mj_fullM(e.m, e.d, dst)
        return encode_array(dst)

    def cmd_contacts(self, req):
        e = self.entry(req)
        m, d = e.m, e.d
        out = []
        for i in range(d.ncon):
            c = d.contact[i]
            force = np.zeros(6)
            if c.efc_address >= 0:
                mujoco.mj_contactForce(m, d, i, force)
            g1, g2 = int(c.geom1), int(c.geom2)
            out.append({
                "geom1": g1,
                "geom2": g2,
                "body1": int(m.geom_bodyid[g1]) if g1 >= 0 else -1,
                "body2": int(m.geom_bodyid[g2]) if g2 >= 0 else -1,
                "pos": encode_array(c.pos)["data"],
                "frame": encode_array(c.frame)["data"],
                "dist": encode_array(c.dist)["data"][0],
                "dim": int(c.dim),
                "includemargin": float(c.includemargin),
                "friction": encode_array(c.friction)["data"],
                "solref": encode_array(c.solref)["data"],
                "solreffriction": encode_array(c.solreffriction)["data"],
                "solimp": encode_array(c.solimp)["data"],
                "mu": float(c.mu),
                "efc_address": int(c.efc_address),
                "exclude": int(c.exclude),
                "force": encode_array(force)["data"],
            })
        return {"ncon": int(d.ncon), "contacts": out}

    def cmd_efc(self, req):
        e = self.entry(req)
        m, d = e.m, e.d
        nefc, nv = int(d.nefc), int(m.nv)
        fields = {}
        for name in dir(d):
            if not name.startswith("efc_") or name.startswith(("efc_J", "efc_AR", "efc_Y")):
                continue
            arr = getattr(d, name)
            if isinstance(arr, np.ndarray) and arr.ndim == 1 and arr.shape[0] == nefc:
                fields[name] = encode_array(arr)["data"]
        dense = np.zeros((nefc, nv))
        if nefc:
            if mujoco.mj_isSparse(m):
                for r in range(nefc):
                    adr, nnz = int(d.efc_J_rowadr[r]), int(d.efc_J_rownnz[r])
                    dense[r, d.efc_J_colind[adr:adr + nnz]] = d.efc_J[adr:adr + nnz]
            else:
                dense[:, :] = d.efc_J[: nefc * nv].reshape(nefc, nv)
        return {"nefc": nefc, "ne": int(d.ne), "nf": int(d.nf), "nl": int(d.nl), "nv": nv,
                "fields": fields, "efc_J": encode_array(dense)}

    def obj_type(self, obj):
        if obj not in OBJ_COUNTS:
            raise RequestError(f"unknown object type {obj!r} (known: {', '.join(OBJ_COUNTS)})")
        return getattr(mujoco.mjtObj, "mjOBJ_" + OBJ_ENUM.get(obj, obj.upper()))

    def cmd_names(self, req):
        e = self.entry(req)
        obj = req.get("obj")
        t = self.obj_type(obj)
        count = int(getattr(e.m, OBJ_COUNTS[obj]))
        return {"names": [mujoco.mj_id2name(e.m, t, i) or "" for i in range(count)]}

    def cmd_name2id(self, req):
        e = self.entry(req)
        return {"id": int(mujoco.mj_name2id(e.m, self.obj_type(req.get("obj")), str(req.get("name"))))}

    def cmd_warnings(self, req):
        e = self.entry(req)
        names = sorted(n for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_"))
        return {"warnings": {n: int(e.d.warning[int(getattr(mujoco.mjtWarning, n))].number) for n in names}}

    def cmd_solver(self, req):
        e = self.entry(req)
        d = e.d
        niter = [int(x) for x in np.asarray(d.solver_niter).ravel()]
        nsolver = len(d.solver) // max(1, len(niter))
        n = min(niter[0], nsolver) if niter else 0
        keys = ["improvement", "gradient", "lineslope", "nactive", "nchange", "neval", "nupdate"]
        stats = {k: [float(getattr(d.solver[i], k)) for i in range(n)] for k in keys}
        return {"nisland": int(d.nisland), "niter": niter, "stats": stats}

    # -- dispatch ---------------------------------------------------------

    def handle(self, line):
        try:
            req = json.loads(line)
        except json.JSONDecodeError as e:
            return {"ok": False, "error": f"request is not JSON: {e}"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "request must be a JSON object"}
        rid = req.get("id")
        cmd = req.get("cmd")
        method = getattr(self, f"cmd_{cmd}", None) if isinstance(cmd, str) else None
        if method is None:
            resp = {"ok": False, "error": f"unknown cmd {cmd!r}"}
        else:
            try:
                resp = {"ok": True, **method(req)}
            except RequestError as e:
                resp = {"ok": False, "error": f"{cmd}: {e}"}
            except Exception as e:  # any MuJoCo or numpy failure is reported, never fatal
                resp = {"ok": False, "error": f"{cmd}: {type(e).__name__}: {e}",
                        "traceback": traceback.format_exc(limit=4)}
        if rid is not None:
            resp["request_id"] = rid
        return resp


def flag_bit(enum, prefix, name):
    attr = prefix + str(name).upper()
    if not hasattr(enum, attr):
        known = sorted(n[len(prefix):].lower() for n in dir(enum) if n.startswith(prefix))
        raise RequestError(f"unknown flag {name!r} (known: {', '.join(known)})")
    return getattr(enum, attr)


def main():
    oracle = Oracle()
    stdin = sys.stdin.buffer
    while True:
        line = stdin.readline()
        if not line:
            return 0
        line = line.strip()
        if not line:
            continue
        resp = oracle.handle(line.decode("utf-8", errors="replace"))
        try:
            text = json.dumps(resp, allow_nan=False)
        except (TypeError, ValueError) as e:
            text = json.dumps({"ok": False, "error": f"response not encodable: {e}",
                               "request_id": resp.get("request_id")})
        _PROTOCOL.write(text + "\n")
        _PROTOCOL.flush()


if __name__ == "__main__":
    sys.exit(main())
