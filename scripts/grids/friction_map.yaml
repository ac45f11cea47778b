# A wider Fig. 20: the stability map over Coulomb and viscous friction, finer in omega_n T.
#   python scripts/sweep.py grid scripts/grids/friction_map.yaml     (docs/sweeps.md)
# 6 objects (3 Tfmax x 2 Csd), each: open loop -> NCT -> KPu, then the NCTF limit at
# 8 omega_n T and a 1 um step at two margins of safety: 6 + 48 + 12 = 66 tasks.
study: stability_map
omega_n_T: [0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.25, 0.4]   # rad
stage:                                  # flat stage parameter names, SI
  friction.coulomb_nm: [0.023, 0.046, 0.092]   # Tfmax, N m
  viscous_nms_per_rad: [0.00097, 0.00194]      # Csd, N m s/rad (Table 1, x2)
seeds: [1]
margins: [0.3, 0.6]
margin_omega_n_T: 0.25
