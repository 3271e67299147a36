# Parameters of the randvib node, for `--ros-args --params-file config/randvib.yaml`:
#   randvib_node --ros-args --params-file config/randvib.yaml
# `/**` applies them to every node, whatever its name and namespace; write
# `/truss_a/randvib:` instead to aim at one node. Values shown are the defaults.
/**:
  ros__parameters:
    model: 'builtin:paper_truss'  # modal model of the secondary structure
    psd: 'paper'                  # paper | gevs-qual | gevs-acceptance | CSV path | 'F:S,F:S' [Hz:g^2/Hz]
    damping_ratio: 0.05           # [-] modal damping ratio zeta, in (0, 1); Q = 1 / (2 zeta)
    modes: 'all'                  # all | auto (the paper's 1 % rule) | 1-based numbers '1-5,7'
    method: 'modal'               # 'modal', 'paper' or 'receptance' (see the README's Methods)
    log_flush: 'chunk'            # chunk | message (each call logged before its reply) | fsync
    # Folders for run-time changes (start-up only, read-only): a model or PSD file set at run
    # time must lie inside data_dir, a log_path inside log_dir; empty = none may be named.
    data_dir: ''
    log_dir: ''
