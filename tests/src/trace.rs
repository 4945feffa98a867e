//! A run's flight as a CSV table, for finding out why a campaign run failed: at each true pose the
//! simulator publishes (at most every 0.1 s), where the vehicle truly was, where its estimate put
//! it, the setpoint it was flying to, the mission's phase and the executive's running task; on the
//! row after each new plan, its path (`x y z` waypoints, `|` between them).

use std::io::Write;
use std::path::PathBuf;

use uav_protocol::bus::Subscriber;
use uav_protocol::msg::{ExecutiveState, MissionStatus, PlanReply, PoseStamped, Setpoint};
use uav_protocol::{Bus, Id, keys};

/// The table's first line.
const HEADER: &str = "t_s,true_x_m,true_y_m,true_z_m,est_x_m,est_y_m,est_z_m,sp_x_m,sp_y_m,sp_z_m,\
                      sp_vx_m_s,sp_vy_m_s,sp_vz_m_s,true_yaw_deg,sp_yaw_deg,phase,task,plan\n";

/// Rows closer in time than this are skipped, ns.
const PERIOD_NS: u64 = 100_000_000;

/// What the rows are made of.
struct Inputs {
    truth: Subscriber<PoseStamped>,
    estimate: Subscriber<PoseStamped>,
    setpoint: Subscriber<Setpoint>,
    status: Subscriber<MissionStatus>,
    executive: Subscriber<ExecutiveState>,
    plan: Subscriber<PlanReply>,
}

/// Subscribes now (so nothing of the run is missed) and returns the task that writes the table to
/// `path` until it is aborted; rows are flushed as they are written, so an aborted task keeps
/// every row.
pub async fn start(bus: &Bus, id: &Id, path: PathBuf) -> anyhow::Result<tokio::task::JoinHandle<()>> {
    let inputs = Inputs {
        truth: bus.subscriber(&keys::truth_pose(id)).await?,
        estimate: bus.subscriber(&keys::pose(id)).await?,
        setpoint: bus.subscriber(&keys::setpoint(id)).await?,
        status: bus.subscriber(&keys::mission_status(id)).await?,
        executive: bus.subscriber(&keys::executive(id)).await?,
        plan: bus.subscriber(&keys::trajectory(id)).await?,
    };
    let mut file = std::io::BufWriter::new(std::fs::File::create(&path)?);
    file.write_all(HEADER.as_bytes())?;
    Ok(tokio::spawn(async move {
        if let Err(e) = write_rows(inputs, &mut file).await {
            eprintln!("trace {}: {e}", path.display());
        }
    }))
}

/// The loop of [`start`].
async fn write_rows(i: Inputs, out: &mut impl Write) -> anyhow::Result<()> {
    let (mut est, mut sp, mut sp_yaw) = ([f64::NAN; 3], [f64::NAN; 6], f64::NAN);
    let (mut phase, mut task, mut plan) = (String::new(), String::new(), String::new());
    let mut last_ns: Option<u64> = None;
    loop {
        tokio::select! {
            biased;
            p = i.estimate.recv_valid() => {
                let q = p?.msg.pose.position;
                est = [q.x, q.y, q.z];
            }
            s = i.setpoint.recv_valid() => {
                let s = s?.msg;
                sp = [s.position.x, s.position.y, s.position.z, s.velocity.x, s.velocity.y, s.velocity.z];
                sp_yaw = uav_fc::frames::wrap_pi(s.yaw_rad).to_degrees();
            }
            s = i.status.recv_valid() => phase = format!("{:?}", s?.msg.phase),
            e = i.executive.recv_valid() => {
                let e = e?.msg;
                task = e.active().map_or(String::new(), |n| n.name.replace(',', ";"));
            }
            r = i.plan.recv_valid() => {
                let path: Vec<String> =
                    r?.msg.path.iter().map(|p| format!("{:.3} {:.3} {:.3}", p.x, p.y, p.z)).collect();
                plan = path.join("|");
            }
            p = i.truth.recv_valid() => {
                let p = p?.msg;
                let now = p.header.stamp.as_ns();
                if last_ns.is_some_and(|l| now.saturating_sub(l) < PERIOD_NS) {
                    continue;
                }
                last_ns = Some(now);
                let q = p.pose.position;
                let yaw = p.pose.orientation.to_unit().map_or(f64::NAN, |o| o.euler_angles().2.to_degrees());
                let cells: Vec<String> = [q.x, q.y, q.z].iter().chain(&est).chain(&sp).chain(&[yaw, sp_yaw])
                    .map(|v| format!("{v:.3}")).collect();
                writeln!(out, "{:.1},{},{phase},{task},{plan}", now as f64 * 1e-9, cells.join(","))?;
                plan.clear();
                out.flush()?;
            }
        }
    }
}
