# Two randvib nodes in one graph, one per structure, under their own namespaces:
#   randvib ros launch launch/truss_and_bracket.yaml
# (with a full ROS install, after `pip install .`: ros2 launch randvib_ros truss_and_bracket.yaml).
# /truss/randvib/ serves the built-in truss (docs/reference-truss.md) on the paper's PSD;
# /bracket/randvib/ the example FE folder examples/bracket_fe (docs/fe-folder.md), installed
# with the package, on the GEVS qualification PSD. Ctrl-C stops both.
launch:
  - node:
      pkg: randvib_ros
      exec: randvib_node
      name: randvib
      namespace: truss
      output: screen
      param:
        # A params file first, then values that override it:
        # - {from: $(find-pkg-share randvib_ros)/config/randvib.yaml}
        - {name: model, value: 'builtin:paper_truss'}
        - {name: psd, value: paper}
        - {name: damping_ratio, value: 0.05}
  - node:
      pkg: randvib_ros
      exec: randvib_node
      name: randvib
      namespace: bracket
      output: screen
      param:
        - {name: model, value: $(find-pkg-share randvib_ros)/examples/bracket_fe}
        - {name: psd, value: gevs-qual}
        - {name: modes, value: auto}
