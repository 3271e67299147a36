# Two randvib nodes in one graph, one per structure, under their own namespaces:
#   randvib ros launch launch/two_trusses.yaml
# (with a full ROS install, after `pip install .`: ros2 launch randvib_ros two_trusses.yaml).
# Their names resolve under /truss_a/randvib/ and /truss_b/randvib/. Ctrl-C stops both.
launch:
  - node:
      pkg: randvib_ros
      exec: randvib_node
      name: randvib
      namespace: truss_a
      output: screen
      param:
        # A params file first, then values that override it:
        # - {from: $(find-pkg-share randvib_ros)/config/randvib.yaml}
        - {name: psd, value: paper}
        - {name: damping_ratio, value: 0.05}
  - node:
      pkg: randvib_ros
      exec: randvib_node
      name: randvib
      namespace: truss_b
      output: screen
      param:
        - {name: psd, value: gevs-qual}
        - {name: modes, value: auto}
