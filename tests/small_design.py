"""The small design used by end-to-end tests: the 39-bus case with classical machines, no
controls, machine damping 8 pu and torque actuators (20 states), fast to synthesise."""

SMALL_DESIGN = {
    "name": "S1",
    "case": "ieee39",
    "description": "small end-to-end test design",
    "operating_point": {"machine_model": "classical", "no_controls": True, "machine_damping": 8.0},
    "signals": {"actuator": "tm", "n_generators": 2, "n_measurements": 2,
                "regulated": ["dw_coi_1_2"]},
    "reduction": {"plant_order": 10, "controller_order": 10},
    "weights": {"w1": {"gain": 1.0, "pole": 2.0}, "w2": {"gain": 1.0},
                "w3": {"gain": 1.0, "zero": 1.0, "pole": 5.0}},
    "specifications": {"zeta_min": 0.05, "alpha": 0.02, "beta": 8.0},
}  # fmt: skip
