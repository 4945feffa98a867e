//! The drone's body in software: a PX4-like MAVLink endpoint (ports, heartbeat modes, acks, offboard
//! rules and failsafes as PX4 SITL), multirotor dynamics, an estimate that drifts like a VIO-fed EKF,
//! collision ground truth and simulated time. Ground truth goes on `sim/truth/**` for tests only.
//!
//! [`Simulation`] is deterministic and steps on demand (tests and a lockstep host drive it directly);
//! [`run`] paces it against the wall clock at a speed factor and publishes time and truth on Zenoh.
//! Cameras and fault injection are still to come.

pub mod battery;
pub mod camera;
pub mod config;
pub mod craft;
pub mod estimator;
pub mod faults;
pub mod net;
pub mod px4;
pub mod stepped;
pub mod testing;
pub mod vehicle;

use std::net::{Ipv4Addr, SocketAddr};
use std::time::Duration;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tokio::sync::watch;
use uav_autonomy::world::World;
use uav_protocol::clock::{NS_PER_S, StampNs, Stopwatch};
use uav_protocol::msg::{Clock as ClockMsg, Collision, Header, Pose, PoseStamped, Time};
use uav_protocol::{Bus, BusError, Id, keys};

use crate::battery::Battery;
use crate::config::SimConfig;
use crate::craft::{Contact, Craft};
use crate::net::Instance;
use crate::px4::streams::LinkMode;
use crate::vehicle::VehicleParams;

/// Why the simulator stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A MAVLink port could not be bound.
    #[error("cannot bind MAVLink port {port}: {source} (is another simulator or PX4 running?)")]
    Bind {
        /// The port.
        port: u16,
        /// OS error.
        source: std::io::Error,
    },
    /// The spawn point is not free.
    #[error("vehicle {index} cannot spawn at ({x:.2}, {y:.2}): {reason}")]
    Spawn {
        /// Vehicle index.
        index: u8,
        /// Spawn x.
        x: f64,
        /// Spawn y.
        y: f64,
        /// Why.
        reason: String,
    },
    /// Zenoh failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// No vehicle has that index.
    #[error("no vehicle {0}")]
    NoVehicle(usize),
}

/// The drone id (`uav/<id>/...`) of vehicle `index`: PX4's system id, `index + 1`.
pub fn vehicle_id(index: u8) -> Id {
    // Digits are always a valid id.
    Id::new((u32::from(index) + 1).to_string()).unwrap_or_else(|_| unreachable!("numeric ids are valid"))
}

/// A world with its vehicles, stepped in fixed simulated-time steps.
#[derive(Debug)]
pub struct Simulation {
    world: World,
    /// The vehicles.
    pub crafts: Vec<Craft>,
    wind_m_s: Vector3<f64>,
    step_ns: u64,
    now_ns: StampNs,
    faults: faults::Faults,
    next_fault: usize,
    cameras: Option<Cameras>,
    /// Per vehicle: the client end of its in-memory onboard link, when attached.
    attached: Vec<Option<uav_fc::link::memory::AutopilotEnd>>,
}

/// The cameras of every vehicle: configuration, the scene they see, and when each renders next.
#[derive(Debug)]
struct Cameras {
    config: config::Cameras,
    scene: camera::Scene,
    /// Per vehicle: next RGB and depth frame times.
    next_ns: Vec<[StampNs; 2]>,
    /// Per vehicle: RGB and depth deliver nothing until these times (the dropout fault).
    dropout_until_ns: Vec<[StampNs; 2]>,
    rng: ChaCha8Rng,
}

/// Which camera a frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraKind {
    /// The colour camera (`rgb8`).
    Rgb,
    /// The depth camera (`16UC1`, mm).
    Depth,
}

/// A rendered image with its camera's intrinsics.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Vehicle index.
    pub vehicle: u8,
    /// Which camera.
    pub kind: CameraKind,
    /// The image, stamped with the simulated time it shows.
    pub image: uav_protocol::msg::Image,
    /// The camera's intrinsics, same stamp.
    pub info: uav_protocol::msg::CameraInfo,
    /// RGB frames: the markers truly visible in them.
    pub markers: Vec<uav_protocol::msg::MarkerDetection>,
}

impl Simulation {
    /// Builds the world's vehicles and binds their MAVLink ports (PX4 SITL numbering: instance `i`
    /// adds `i` to every port).
    pub fn new(world: World, config: &SimConfig) -> Result<Self, SimError> {
        Self::build(world, config, false)
    }

    /// The same simulation with each vehicle's onboard link in memory instead of on UDP (no GCS
    /// link), for a lockstep host or [`stepped::SteppedFlight`].
    pub fn in_memory(world: World, config: &SimConfig) -> Result<Self, SimError> {
        Self::build(world, config, true)
    }

    fn build(world: World, config: &SimConfig, in_memory: bool) -> Result<Self, SimError> {
        let mut crafts = Vec::new();
        // The world's start, or the free floor nearest below its first exploration point.
        let spawn0 = config.spawn_xy.unwrap_or_else(|| world.start_xy());
        for i in 0..config.vehicles {
            let index = i as u8;
            let spawn = config.spawns.get(i as usize).map_or_else(
                || Vector3::new(spawn0[0] + config.spacing_m * f64::from(i), spawn0[1], 0.0),
                |s| Vector3::new(s[0], s[1], 0.0),
            );
            check_spawn(&world, index, &spawn)?;
            let m = &config.mavlink;
            let offset = |port: u16| if port == 0 { 0 } else { port.saturating_add(u16::from(index)) };
            let remote = |port: u16| (port != 0).then(|| SocketAddr::from((Ipv4Addr::LOCALHOST, port)));
            let mut links = if in_memory {
                vec![Instance::memory(LinkMode::Onboard, config.seed.wrapping_add(u64::from(i)))]
            } else {
                vec![bind(
                    offset(m.onboard_local_port),
                    remote(offset(m.onboard_remote_port)),
                    LinkMode::Onboard,
                )?]
            };
            if m.gcs_link && !in_memory {
                links.push(bind(offset(m.gcs_local_port), remote(m.gcs_remote_port), LinkMode::Normal)?);
            }
            // Checked when the configuration was validated.
            if let Ok(key) = uav_fc::wire::parse_signing_key(&m.signing_key) {
                for link in &mut links {
                    link.set_signing_key(key);
                }
            }
            let rng = ChaCha8Rng::seed_from_u64(config.seed.wrapping_add(u64::from(i) * 7919));
            crafts.push(Craft::new(
                index,
                config.profile,
                spawn,
                std::f64::consts::FRAC_PI_2,
                VehicleParams::default(),
                config.estimator.clone(),
                Battery::new(config.battery_mah, config.hover_current_a),
                rng,
                links,
                world.drone.radius_m,
            ));
        }
        let world_for_cameras = world.clone();
        Ok(Self {
            attached: (0..crafts.len()).map(|_| None).collect(),
            world,
            crafts,
            wind_m_s: Vector3::from(config.wind_m_s),
            step_ns: (NS_PER_S as f64 / config.physics_rate_hz) as u64,
            now_ns: 0,
            faults: Vec::new(),
            next_fault: 0,
            cameras: config.cameras.clone().map(|c| Cameras {
                scene: camera::Scene::new(
                    &world_for_cameras,
                    uav_autonomy::aruco::Dictionary::predefined(c.dictionary),
                ),
                config: c,
                next_ns: vec![[0, 0]; config.vehicles as usize],
                dropout_until_ns: vec![[0, 0]; config.vehicles as usize],
                rng: ChaCha8Rng::seed_from_u64(config.seed ^ 0x00ca_3e7a),
            }),
        })
    }

    /// The images due at the current time (render from each vehicle's true pose).
    pub fn due_frames(&mut self) -> Vec<Frame> {
        let Some(cams) = self.cameras.as_mut() else { return Vec::new() };
        let now = self.now_ns;
        let mut frames = Vec::new();
        for craft in &self.crafts {
            let index = usize::from(craft.index);
            let s = &craft.vehicle.state;
            let world_from_body =
                nalgebra::Isometry3::from_parts(nalgebra::Translation3::from(s.position), s.attitude);
            for (slot, kind) in [(0, CameraKind::Rgb), (1, CameraKind::Depth)] {
                if now < cams.next_ns[index][slot] {
                    continue;
                }
                let cfg = if kind == CameraKind::Rgb { &cams.config.rgb } else { &cams.config.depth };
                cams.next_ns[index][slot] = now + (NS_PER_S as f64 / cfg.rate_hz) as u64;
                if now < cams.dropout_until_ns[index][slot] {
                    continue;
                }
                let pose = world_from_body
                    * camera::forward_camera(Vector3::from(cfg.position_m), cfg.pitch_down_deg);
                let id = vehicle_id(craft.index);
                let frame_id = if kind == CameraKind::Rgb {
                    uav_protocol::frames::rgb_camera(&id)
                } else {
                    uav_protocol::frames::depth_camera(&id)
                };
                let header = Header::new(now, frame_id);
                let (image, markers) = match kind {
                    CameraKind::Rgb => {
                        let f = camera::render(
                            &cams.scene,
                            &cfg.pinhole,
                            &pose,
                            &cfg.colour,
                            &mut cams.rng,
                            &header,
                        );
                        (f.image, f.markers)
                    }
                    CameraKind::Depth => (
                        camera::render_depth(
                            &cams.scene,
                            &cfg.pinhole,
                            &pose,
                            &cfg.depth,
                            &mut cams.rng,
                            &header,
                        ),
                        Vec::new(),
                    ),
                };
                frames.push(Frame {
                    vehicle: craft.index,
                    kind,
                    info: cfg.pinhole.info(header),
                    image,
                    markers,
                });
            }
        }
        frames
    }

    /// Schedules `faults` (sorted by time; see [`faults`]).
    pub fn set_faults(&mut self, faults: faults::Faults) {
        self.faults = faults;
        self.next_fault = 0;
    }

    fn fire_faults(&mut self) {
        while let Some(f) = self.faults.get(self.next_fault).filter(|f| f.at_ns <= self.now_ns) {
            let f = f.clone();
            self.next_fault += 1;
            tracing::warn!("fault at t = {:.2} s: {:?}", self.now_ns as f64 / NS_PER_S as f64, f.kind);
            if let faults::FaultKind::Obstacle(b) = &f.kind {
                self.world.boxes.push(b.clone());
                if let Some(c) = self.cameras.as_mut() {
                    c.scene.set_world(&self.world);
                }
                continue;
            }
            let now = self.now_ns;
            if let faults::FaultKind::CameraDropout { duration_ns, rgb, depth } = f.kind
                && let Some(c) = self.cameras.as_mut()
            {
                for (index, until) in c.dropout_until_ns.iter_mut().enumerate() {
                    if f.vehicle.is_none_or(|v| usize::from(v) == index) {
                        for (slot, on) in [(0, rgb), (1, depth)] {
                            if on {
                                until[slot] = now + duration_ns;
                            }
                        }
                    }
                }
            }
            for craft in self.crafts.iter_mut().filter(|c| f.vehicle.is_none_or(|v| v == c.index)) {
                craft.apply(now, &f.kind);
            }
        }
    }

    /// Simulated time, ns since boot.
    pub fn now_ns(&self) -> StampNs {
        self.now_ns
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Advances one physics step; returns the contacts that started, with their vehicle index.
    pub fn step(&mut self) -> Vec<(u8, Contact)> {
        for (craft, end) in self.crafts.iter_mut().zip(&self.attached) {
            if let (Some(end), Some(link)) = (end, craft.links.first_mut()) {
                for datagram in end.take_incoming() {
                    link.push_incoming(datagram);
                }
            }
        }
        self.now_ns += self.step_ns;
        self.fire_faults();
        let dt_s = self.step_ns as f64 / NS_PER_S as f64;
        let mut contacts = Vec::new();
        // Vehicles meet where they were at the start of the step: the same for both of a pair.
        let positions: Vec<_> = self.crafts.iter().map(|c| (c.index, c.vehicle.state.position)).collect();
        for craft in &mut self.crafts {
            for c in craft.step(self.now_ns, dt_s, &self.world, &self.wind_m_s, &positions) {
                tracing::warn!("vehicle {} collided with {} at {:?}", craft.index, c.obstacle, c.position);
                contacts.push((craft.index, c));
            }
        }
        for (craft, end) in self.crafts.iter_mut().zip(&self.attached) {
            if let (Some(end), Some(link)) = (end, craft.links.first_mut()) {
                for datagram in link.take_outgoing() {
                    end.send(datagram);
                }
            }
        }
        contacts
    }

    /// Connects vehicle `index`'s onboard link (in memory: [`Simulation::in_memory`]) to the
    /// `memory://NAME` MAVLink link registered as `name`, which a drone's fc node then opens; the
    /// datagrams cross at every step.
    pub fn attach(&mut self, index: usize, name: &str) -> Result<(), SimError> {
        let slot = self.attached.get_mut(index).ok_or(SimError::NoVehicle(index))?;
        *slot = Some(uav_fc::link::memory::register(name));
        Ok(())
    }
}

fn bind(local: u16, remote: Option<SocketAddr>, mode: LinkMode) -> Result<Instance, SimError> {
    Instance::bind(local, remote, mode).map_err(|source| SimError::Bind { port: local, source })
}

fn check_spawn(world: &World, index: u8, spawn: &Vector3<f64>) -> Result<(), SimError> {
    let centre = nalgebra::Point3::new(spawn.x, spawn.y, world.drone.radius_m);
    let err = |reason: String| SimError::Spawn { index, x: spawn.x, y: spawn.y, reason };
    if !world.bounds.contains(&centre) {
        return Err(err("outside the world bounds".into()));
    }
    if let Some(b) = world.boxes.iter().find(|b| b.signed_distance(&centre) < world.drone.radius_m) {
        return Err(err(format!("inside or touching box {}", b.name)));
    }
    Ok(())
}

/// One vehicle's camera publishers; intrinsics go out once per second, as a driver's do.
struct ImagePublishers {
    rgb: uav_protocol::bus::Publisher<uav_protocol::msg::Image>,
    rgb_info: uav_protocol::bus::Publisher<uav_protocol::msg::CameraInfo>,
    depth: uav_protocol::bus::Publisher<uav_protocol::msg::Image>,
    depth_info: uav_protocol::bus::Publisher<uav_protocol::msg::CameraInfo>,
    markers: uav_protocol::bus::Publisher<uav_protocol::msg::MarkerDetectionArray>,
    next_info_ns: [StampNs; 2],
}

impl ImagePublishers {
    async fn publish(&mut self, now_ns: StampNs, frame: Frame) -> Result<(), BusError> {
        let (image, info, slot) = match frame.kind {
            CameraKind::Rgb => (&mut self.rgb, &mut self.rgb_info, 0),
            CameraKind::Depth => (&mut self.depth, &mut self.depth_info, 1),
        };
        image.put(&frame.image).await?;
        if frame.kind == CameraKind::Rgb {
            let truth = uav_protocol::msg::MarkerDetectionArray {
                header: frame.image.header.clone(),
                detections: frame.markers,
            };
            self.markers.put(&truth).await?;
        }
        if now_ns >= self.next_info_ns[slot] {
            self.next_info_ns[slot] = now_ns + NS_PER_S;
            info.put(&frame.info).await?;
        }
        Ok(())
    }
}

/// Physics steps between two yields of a simulator loop: one that never yields starves the tasks
/// sharing its runtime thread (the drone's MAVLink client, in tests).
pub const MAX_STEPS_PER_BATCH: u32 = 20;

/// Paces simulated time against the wall clock, or against the async runtime's clock.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    wall: Stopwatch,
    speed: f64,
    /// The runtime's start (`Pacer::runtime`).
    runtime: Option<tokio::time::Instant>,
}

impl Pacer {
    /// Starts now at `speed` simulated seconds per real second.
    pub fn new(speed: f64) -> Self {
        Self { wall: Stopwatch::start(), speed, runtime: None }
    }

    /// Simulated time that follows the async runtime's clock, one to one. Under a lockstep host
    /// that clock is paused and moves only when every task waits, so the simulation steps only
    /// once the drone has done all it had to.
    pub fn runtime() -> Self {
        Self { wall: Stopwatch::start(), speed: 1.0, runtime: Some(tokio::time::Instant::now()) }
    }

    /// The simulated time the pacing clock allows now.
    pub fn allowed_ns(&self) -> StampNs {
        let elapsed = self.runtime.map_or_else(|| self.wall.elapsed(), |start| start.elapsed());
        (elapsed.as_secs_f64() * self.speed * NS_PER_S as f64) as StampNs
    }

    /// Real seconds since the start.
    pub fn wall_s(&self) -> f64 {
        self.wall.elapsed().as_secs_f64()
    }
}

/// Runs `sim` paced at `speed` until `shutdown` turns true, publishing `sim/clock` at
/// `clock_rate_hz` and each vehicle's true pose and collisions on `sim/truth/<id>/...`. Returns the
/// final simulation time.
pub async fn run(
    sim: Simulation,
    config: &SimConfig,
    bus: &Bus,
    shutdown: watch::Receiver<bool>,
) -> Result<StampNs, SimError> {
    run_paced(sim, config, bus, shutdown, Pacer::new(config.speed)).await
}

/// [`run`] with its own pacing (a lockstep host passes [`Pacer::runtime`]).
pub async fn run_paced(
    mut sim: Simulation,
    config: &SimConfig,
    bus: &Bus,
    mut shutdown: watch::Receiver<bool>,
    pacer: Pacer,
) -> Result<StampNs, SimError> {
    let mut clock_pub = bus.publisher(&keys::sim_clock()).await?;
    let mut truth_pubs = Vec::new();
    let mut collision_pubs = Vec::new();
    let mut image_pubs = Vec::new();
    for craft in &sim.crafts {
        let id = vehicle_id(craft.index);
        truth_pubs.push(bus.publisher(&keys::truth_pose(&id)).await?);
        collision_pubs.push(bus.publisher(&keys::truth_collision(&id)).await?);
        image_pubs.push(ImagePublishers {
            rgb: bus.publisher(&keys::rgb(&id)).await?,
            rgb_info: bus.publisher(&keys::rgb_info(&id)).await?,
            depth: bus.publisher(&keys::depth(&id)).await?,
            depth_info: bus.publisher(&keys::depth_info(&id)).await?,
            markers: bus.publisher(&keys::truth_markers(&id)).await?,
            next_info_ns: [0, 0],
        });
    }
    let clock_period_ns = (NS_PER_S as f64 / config.clock_rate_hz) as u64;
    let truth_period_ns = (NS_PER_S as f64 / config.truth_rate_hz) as u64;
    let (mut next_clock_ns, mut next_truth_ns) = (0, 0);
    tracing::info!(
        "simulating {} with {} vehicle(s), profile {:?}, at {}x",
        sim.world.name,
        sim.crafts.len(),
        config.profile,
        config.speed
    );
    loop {
        // Catch up with the simulated time the wall clock allows, in batches, yielding between them.
        let allowed_ns = pacer.allowed_ns();
        let mut batch = 0;
        while sim.now_ns() < allowed_ns && batch < MAX_STEPS_PER_BATCH {
            batch += 1;
            for (index, contact) in sim.step() {
                let craft = &sim.crafts[usize::from(index)];
                let msg = Collision {
                    header: Header::new(sim.now_ns(), "world"),
                    vehicle: u32::from(index),
                    obstacle: contact.obstacle,
                    position: contact.position.into(),
                    penetration_m: contact.penetration_m,
                    count: craft.collisions,
                };
                collision_pubs[usize::from(index)].put(&msg).await?;
            }
            let now = sim.now_ns();
            for frame in sim.due_frames() {
                image_pubs[usize::from(frame.vehicle)].publish(now, frame).await?;
            }
            if now >= next_truth_ns {
                next_truth_ns = now + truth_period_ns;
                for (craft, publisher) in sim.crafts.iter().zip(&mut truth_pubs) {
                    let s = &craft.vehicle.state;
                    let msg = PoseStamped {
                        header: Header::new(now, "world"),
                        pose: Pose::new(s.position, s.attitude),
                    };
                    publisher.put(&msg).await?;
                }
            }
            if now >= next_clock_ns {
                next_clock_ns = now + clock_period_ns;
                clock_pub.put(&ClockMsg { clock: Time::from_ns(now) }).await?;
            }
        }
        tokio::select! {
            biased;
            _ = shutdown.changed() => break,
            () = tokio::time::sleep(Duration::from_millis(1)) => {}
        }
    }
    Ok(sim.now_ns())
}
