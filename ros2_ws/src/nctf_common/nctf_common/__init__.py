"""What ballscrew_sim and nctf_controller must agree on, in one place (neither package
depends on the other): `cdr` (per-sample messages packed by hand), `qos` (the control
loop's and the recorded streams' QoS), `timing` (the sample period) and `node_main`
(main() with a clean stop)."""
