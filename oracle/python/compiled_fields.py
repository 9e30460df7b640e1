#!/usr/bin/env python3
"""Prints MuJoCo's compiled model fields as JSON, for the MJCF oracle tests.

Usage:
  compiled_fields.py FILE.xml...   -> {"FILE.xml": {"field": [flat values], ...} | {"error": "..."}}
  compiled_fields.py --suite-dir   -> the installed dm_control suite directory
"""
import json
import os
import sys

import mujoco

FIELDS = [
    "body_parentid", "body_mass", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_inertia", "body_mocapid",
    "jnt_type", "jnt_axis", "jnt_pos", "jnt_range", "jnt_limited", "jnt_stiffness", "jnt_margin", "jnt_solref", "jnt_solimp",
    "qpos0", "qpos_spring", "dof_damping", "dof_armature", "dof_frictionloss", "dof_solref", "dof_solimp",
    "geom_type", "geom_bodyid", "geom_size", "geom_pos", "geom_quat", "geom_friction", "geom_condim", "geom_contype",
    "geom_conaffinity", "geom_priority", "geom_solmix", "geom_solref", "geom_solimp", "geom_margin", "geom_gap",
    "site_type", "site_bodyid", "site_size", "site_pos", "site_quat",
    "actuator_trnid", "actuator_gear", "actuator_ctrlrange", "actuator_ctrllimited", "actuator_forcerange",
    "actuator_forcelimited", "actuator_actrange", "actuator_actlimited", "actuator_dyntype", "actuator_gaintype",
    "actuator_biastype", "actuator_dynprm", "actuator_gainprm", "actuator_biasprm",
    "pair_geom1", "pair_geom2", "pair_dim", "pair_friction", "pair_solref", "pair_solreffriction", "pair_solimp",
    "pair_margin", "pair_gap", "exclude_signature", "actuator_trntype",
    "tendon_adr", "tendon_num", "wrap_type", "wrap_objid", "wrap_prm", "tendon_limited", "tendon_range", "tendon_margin",
    "tendon_stiffness", "tendon_damping", "tendon_frictionloss", "tendon_lengthspring", "tendon_length0",
    "tendon_solref_lim", "tendon_solimp_lim", "tendon_solref_fri", "tendon_solimp_fri", "tendon_invweight0",
    "eq_type", "eq_obj1id", "eq_obj2id", "eq_active0", "eq_solref", "eq_solimp", "eq_data",
    "sensor_type", "sensor_datatype", "sensor_needstage", "sensor_objtype", "sensor_objid", "sensor_reftype",
    "sensor_refid", "sensor_dim", "sensor_adr", "sensor_cutoff", "sensor_noise",
    "key_time", "key_qpos", "key_qvel", "key_act", "key_ctrl", "key_mpos", "key_mquat",
]

# Sizes returned as one-number fields.
SIZES = ["nexclude", "nsensor", "nsensordata", "nkey"]

OPTION_FIELDS = ["timestep", "gravity", "wind", "magnetic", "density", "viscosity", "impratio", "tolerance",
                 "ls_tolerance", "noslip_tolerance", "ccd_tolerance", "integrator", "cone", "jacobian", "solver",
                 "iterations", "ls_iterations", "noslip_iterations", "ccd_iterations", "o_margin", "o_solref",
                 "o_solimp", "o_friction", "disableflags", "enableflags"]


def flat(x):
    try:
        return [float(v) for v in x.flatten()]
    except AttributeError:
        return [float(x)]


def fields(path):
    m = mujoco.MjModel.from_xml_path(path)
    out = {f: flat(getattr(m, f)) for f in FIELDS}
    for n in SIZES:
        out[n] = [float(getattr(m, n))]
    for f in OPTION_FIELDS:
        out["opt_" + f] = flat(getattr(m.opt, f)) if hasattr(getattr(m.opt, f), "flatten") else [float(getattr(m.opt, f))]
    return out


def main():
    if sys.argv[1:] == ["--suite-dir"]:
        import dm_control.suite
        print(os.path.dirname(dm_control.suite.__file__))
        return
    result = {}
    for path in sys.argv[1:]:
        try:
            result[path] = fields(path)
        except Exception as e:  # the test reports MuJoCo's message
            result[path] = {"error": str(e)}
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
