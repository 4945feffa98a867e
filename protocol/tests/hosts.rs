use std::time::Duration;

use tokio::time::timeout;
use uav_protocol::clock::{Clock, NS_PER_S};
use uav_protocol::example::{Follower, Talker};
use uav_protocol::host::ZenohHost;
use uav_protocol::keys::{self, Id};
use uav_protocol::lockstep::Lockstep;
use uav_protocol::msg::{MissionStatus, Setpoint};
use uav_protocol::testing::loopback_pair;
use uav_protocol::{Envelope, Message};

use crate::TIMEOUT;

fn id() -> Id {
    Id::new("1").unwrap()
}

fn run_lockstep() -> Vec<(u64, Setpoint)> {
    let mut host = Lockstep::new();
    host.add(Box::new(Talker::new(id(), 10.0))).unwrap();
    host.add(Box::new(Follower::new(id()))).unwrap();
    let tap = host.tap("uav/1/fc/setpoint").unwrap();
    host.run_until(NS_PER_S, |_| false).unwrap();
    host.tapped(tap).decoded::<Setpoint>()
}

#[test]
fn lockstep_runs_the_pair_in_simulated_time() {
    let setpoints = run_lockstep();
    // Ticks at 0, 0.1, ..., 1.0 s: eleven poses, each followed at the same instant.
    assert_eq!(setpoints.len(), 11);
    for (t, sp) in &setpoints {
        let pose = Talker::pose_at(*t);
        assert!((sp.position.z - (pose.position.z + 1.0)).abs() < 1e-12);
        assert!((sp.position.x - pose.position.x).abs() < 1e-12);
        assert_eq!(sp.header.stamp.as_ns(), *t);
    }
}

#[test]
fn lockstep_is_deterministic() {
    let a = run_lockstep();
    let b = run_lockstep();
    let bytes = |v: &[(u64, Setpoint)]| {
        v.iter().map(|(t, s)| (*t, uav_protocol::codec::encode(s).unwrap())).collect::<Vec<_>>()
    };
    assert_eq!(bytes(&a), bytes(&b));
}

#[test]
fn lockstep_serves_queries() {
    let mut host = Lockstep::new();
    host.add(Box::new(Talker::new(id(), 10.0))).unwrap();
    host.add(Box::new(Follower::new(id()))).unwrap();
    host.run_until(NS_PER_S / 2, |_| false).unwrap();
    let request =
        Envelope { key: Follower::service_key(&id()), type_name: String::new(), payload: Vec::new() };
    let reply = host.query(&request).unwrap();
    assert_eq!(reply.type_name, MissionStatus::TYPE_NAME);
    assert_eq!(reply.decode::<MissionStatus>().unwrap().exploration_points_reached, 6);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn zenoh_host_runs_the_same_pair_across_sessions() {
    let (a, b, _) = timeout(TIMEOUT, loopback_pair()).await.unwrap().unwrap();
    // Talker in one session on a mock clock; follower in the other; the test drives time.
    let clock = Clock::mock(0);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut talker_host = ZenohHost::new(a.clone(), clock.clone());
    talker_host.add(Box::new(Talker::new(id(), 10.0)));
    let mut follower_host = ZenohHost::new(b.clone(), clock.clone());
    follower_host.add(Box::new(Follower::new(id())));
    let setpoints = a.subscriber(&keys::setpoint(&id())).await.unwrap();
    let poses = b.subscriber(&keys::pose(&id())).await.unwrap();
    let h1 = tokio::spawn(follower_host.run(stop_rx.clone()));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let h2 = tokio::spawn(talker_host.run(stop_rx.clone()));
    for _ in 0..3 {
        let pose = timeout(TIMEOUT, poses.recv()).await.unwrap().unwrap().msg;
        let sp = timeout(TIMEOUT, setpoints.recv()).await.unwrap().unwrap().msg;
        assert!((sp.position.z - pose.pose.position.z - 1.0).abs() < 1e-12);
        clock.advance(NS_PER_S / 10);
    }
    // The follower answers queries through the host (its service is known to the other session by
    // now, as its samples are; a bounded retry covers a slow declaration all the same).
    let mut reply = None;
    for _ in 0..50 {
        match a.raw_query(&Follower::service_key(&id()), "", Vec::new(), TIMEOUT).await {
            Ok(envelope) => {
                reply = Some(envelope.decode::<MissionStatus>().unwrap());
                break;
            }
            Err(_) => tokio::time::sleep(Duration::from_millis(100)).await,
        }
    }
    let reply = reply.expect("the follower's service answered within 5 s");
    assert!(reply.exploration_points_reached >= 3);
    stop_tx.send(true).unwrap();
    timeout(TIMEOUT, h1).await.unwrap().unwrap().unwrap();
    timeout(TIMEOUT, h2).await.unwrap().unwrap().unwrap();
}

/// Asks the follower for its count at its first tick and publishes the answer as its own status.
struct Asker;

impl uav_protocol::Node for Asker {
    fn name(&self) -> &'static str {
        "asker"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(NS_PER_S / 2)
    }
    fn on_tick(&mut self, now_ns: u64, out: &mut uav_protocol::Outbox) {
        if now_ns == NS_PER_S / 2 {
            let request =
                Envelope { key: Follower::service_key(&id()), type_name: String::new(), payload: Vec::new() };
            out.query_raw(request, 7, NS_PER_S);
        }
    }
    fn on_reply(
        &mut self,
        _now_ns: u64,
        token: u64,
        reply: uav_protocol::node::QueryResult,
        out: &mut uav_protocol::Outbox,
    ) {
        assert_eq!(token, 7);
        if let Ok(status) = reply.unwrap().decode::<MissionStatus>() {
            out.publish(&keys::mission_status(&id()), &status);
        }
    }
}

#[test]
fn lockstep_routes_an_answer_given_later_to_the_asking_node() {
    let mut host = Lockstep::new();
    host.latency_ns = 1_000;
    host.add(Box::new(Talker::new(id(), 10.0))).unwrap();
    host.add(Box::new(Follower::new(id()))).unwrap();
    host.add(Box::new(Asker)).unwrap();
    let tap = host.tap(keys::mission_status(&id()).as_str()).unwrap();
    host.run_until(NS_PER_S, |_| false).unwrap();
    let answers = host.tapped(tap).decoded::<MissionStatus>();
    // Asked at 0.5 s, when the follower has seen the poses of 0 to 0.4 s (the one of 0.5 s is 1 us
    // on its way); answered a round trip later.
    assert_eq!(answers.len(), 1);
    assert_eq!(answers[0].0, NS_PER_S / 2 + 3_000, "a round trip and the publication's latency");
    assert_eq!(answers[0].1.exploration_points_reached, 5);
}
