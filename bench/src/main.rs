//! `bench`: latency benchmarks of the transport and of the whole loop (being written).

fn main() {
    eprintln!(
        "bench: the latency benchmarks are not written yet; `cargo bench -p bench` runs the core micro-benchmarks"
    );
    std::process::exit(1);
}
