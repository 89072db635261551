# The single-stop design point (the paper's Fig. 5 case, r = 0.6) with Hunt-Crossley contact
# (n = 1.5, Flores et al.'s damping) at the stop, from soft rubber to steel on steel: a_ss,
# the peak force, the contact time and the penetration against the contact stiffness.
# The bob is a 40 g steel ball (radius R = 1.07 cm) on a flat face of the material; Hertz
# gives k = 4/3 E* sqrt(R) with 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2 (docs/contact.md;
# nu = 0.5 for rubber, 0.45 polyurethane, 0.4 nylon, 0.33 aluminium, 0.3 steel):
#   soft rubber (E = 2 MPa)        k = 3.7e5 N/m^1.5
#   polyurethane (E = 50 MPa)      k = 8.6e6
#   nylon (E = 3 GPa)              k = 4.9e8
#   aluminium (E = 70 GPa)         k = 8.1e9
#   steel on steel (E = 210 GPa)   k = 1.6e10
#   sweep config/sweeps/contact_stiffness.yaml --out out/contact
title: "single stop, Hunt–Crossley contact, μ = 0.04, r = 0.6, Ω = 1.5 rad/s"
base: ../paper_single.yaml
set:
  model.contact: hunt_crossley
  contact.exponent: 1.5
  contact.damping_model: flores
duration: 300
steady_periods: 20
vary:
  contact.stiffness: {start: 3.7e5, stop: 1.6e10, num: 16, spacing: log}   # k [N/m^1.5]
