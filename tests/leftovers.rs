//! A run leaves nothing behind in /dev/shm or /tmp/iceoryx2.

use crate::util::{Run, assert_success};

#[test]
fn no_iceoryx2_files_remain_after_a_run() {
    let run = Run::new("lo");
    let out = run.etcosim(&["run", "example1-static", "--duration", "500ms"]);
    assert_success(&out, "short run");
    // Checked before the guard's own cleanup runs: the run must clean up itself.
    let left = run.leftovers();
    assert!(left.is_empty(), "files of run {} left behind: {left:?}", run.id);
    assert_eq!(run.report()["leftover_files"], serde_json::json!([]));
    // And nothing of it is still registered with iceoryx2.
    assert!(etcosim_ipc::cleanup::run_nodes(&run.id).unwrap().is_empty());
    assert!(etcosim_ipc::cleanup::run_services(&run.id).unwrap().is_empty());
}
