//! # plant-proc: the master clock
//!
//! The plant integrates `ẋ = f(x, u, w)` one tick at a time with the held
//! control (zero-order hold), publishes a [`StateSample`] per tick and takes in
//! the controller's [`ControlUpdate`](etcosim_core::wire::ControlUpdate)s.
//! The loop around the model (the deadline grid, realtime and lockstep, the
//! updates, latency, checkpoints, live counters, the end of the run) is the
//! runtime's clocked stage ([`etcosim_runtime::clocked`]); this crate is the
//! model's side of it: the integration, [`etcosim_core::closed_loop::PlantStep`],
//! the same code `sim` runs, and the trajectory record.

use etcosim_core::closed_loop::{PlantStep, TrajectoryPoint};
use etcosim_core::plant::Plant as _;
use etcosim_core::report::{write_trajectory_header, write_trajectory_row};
use etcosim_core::wire::{StateSample, pack};
use etcosim_core::{Dims, Input};
use etcosim_ipc::Transport;
use etcosim_runtime::clocked::{Clocked, run_clocked};
use etcosim_runtime::config::{ProcessConfig, Role};
use etcosim_runtime::exit::{Process, ProcessRun};
use etcosim_runtime::live::PlantCheckpoint;
use etcosim_runtime::part::{PlantEnd, PlantFigures};
use etcosim_runtime::records::RecordWriter;
use etcosim_runtime::stage::StageError;

pub use etcosim_runtime::clocked::{DRAIN_TIMEOUT, LOCKSTEP_PEER_TIMEOUT};

/// The plant process.
pub struct Plant;

impl Process for Plant {
    const ROLE: Role = Role::Plant;
    type Error = StageError;
    fn run_with<T: Transport>(config: &ProcessConfig, transport: &T) -> ProcessRun<StageError> {
        run_clocked::<T, PlantModel>(config, transport)
    }
}

/// The plant's own part of the loop: the model and its trajectory.
struct PlantModel {
    plant: PlantStep,
    config: ProcessConfig,
    dims: Dims,
    trajectory: RecordWriter,
    /// A trajectory row every this many ticks (at most about 20 000 rows a run).
    traj_every: u64,
}

impl PlantModel {
    fn write_trajectory_row(&mut self) -> std::io::Result<()> {
        let d = self.dims;
        let (z_energy, w_energy) = self.plant.energies();
        let point = TrajectoryPoint {
            tick: self.plant.tick(),
            t: self.plant.time(),
            x: *self.plant.state(),
            u: *self.plant.input(),
            z: self.plant.output_now(),
            w: self.plant.disturbance_now(),
            z_energy,
            w_energy,
        };
        write_trajectory_row(self.trajectory.row(), &point, d.n, d.m, d.p, d.q)
    }
}

impl Clocked for PlantModel {
    fn new(config: &ProcessConfig) -> Result<Self, StageError> {
        let s = &config.scenario;
        let model = s.loop_model();
        let plant =
            PlantStep::new(model.plant, model.disturbance, s.x0_state(), s.timing.h(), s.timing.substeps);
        let dims = plant.plant().dims();
        let mut header = Vec::new();
        write_trajectory_header(&mut header, dims.n, dims.m, dims.p, dims.q)?;
        // Incarnations after a restart append to the same trajectory.
        let trajectory = RecordWriter::open(
            &config.out_dir.join("trajectory.csv"),
            std::str::from_utf8(&header).unwrap_or_default(),
        )?;
        let traj_every = (s.timing.ticks() / 20_000).max(1);
        Ok(PlantModel { plant, config: config.clone(), dims, trajectory, traj_every })
    }

    fn tick(&self) -> u64 {
        self.plant.tick()
    }

    fn time(&self) -> f64 {
        self.plant.time()
    }

    fn finite(&self) -> bool {
        self.plant.state().iter().all(|v| v.is_finite())
    }

    #[inline]
    fn advance(&mut self, switches: &[(f64, Input)]) {
        self.plant.advance_with_switches(switches);
    }

    fn resume(&mut self, ck: &PlantCheckpoint, due: u64) {
        let s = &self.config.scenario;
        let model = s.loop_model();
        self.plant = PlantStep::resume(
            model.plant,
            model.disturbance,
            ck.tick,
            ck.x,
            ck.u,
            (ck.z_energy, ck.w_energy),
            s.timing.h(),
            s.timing.substeps,
        );
        while self.plant.tick() < due {
            self.plant.advance();
        }
    }

    fn save(&self, ck: &mut PlantCheckpoint) {
        (ck.z_energy, ck.w_energy) = self.plant.energies();
        ck.tick = self.plant.tick();
        ck.x = *self.plant.state();
        ck.u = *self.plant.input();
    }

    #[inline]
    fn fill(&self, m: &mut StateSample) {
        let d = self.dims;
        m.n = d.n as u32;
        m.m = d.m as u32;
        m.q = d.q as u32;
        m.p = d.p as u32;
        m.x = pack(self.plant.state().as_slice(), d.n);
        m.z = pack(self.plant.output_now().as_slice(), d.p);
        m.w = pack(self.plant.disturbance_now().as_slice(), d.q);
        m.u = pack(self.plant.input().as_slice(), d.m);
    }

    fn record(&mut self, k: u64) -> std::io::Result<()> {
        if k.is_multiple_of(self.traj_every) {
            self.write_trajectory_row()?;
            if (k / self.traj_every).is_multiple_of(100) {
                // Whole rows every 100 samples, so a kill -9 loses little.
                self.trajectory.flush()?;
            }
        }
        Ok(())
    }

    fn record_end(&mut self) -> std::io::Result<()> {
        self.write_trajectory_row()
    }

    fn idle(&mut self) {
        let _ = self.trajectory.flush();
    }

    fn stop(&mut self, figures: &mut PlantFigures) {
        let _ = self.trajectory.flush();
        let (z_energy, w_energy) = self.plant.energies();
        figures.end = Some(PlantEnd {
            t: self.plant.time(),
            x: self.plant.state().as_slice()[..self.dims.n].to_vec(),
            z_energy,
            w_energy,
        });
        figures.inputs = self.dims.m as u32;
    }
}
