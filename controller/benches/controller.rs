//! Criterion benchmarks for the quantizer and the gossip law (and one z-system trial).
//!
//! `cargo bench -p controller` prints the time per call; the gossip law on cells is compared
//! with the same law on real values (`gossip/pair_real`) in the same run.
#![allow(missing_docs)]
use controller::simulate::Simulator;
use controller::zsystem::{ZState, ZSystem};
use controller::{
    AngleUpdate, Cell, LogPolarQuantizer, Omega, Polar, gossip_pair, gossip_pair_real,
};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn quantizer(c: &mut Criterion) {
    let q = LogPolarQuantizer::new(1.25, 16).expect("valid quantizer");
    let points: Vec<Polar> = (0..1024)
        .map(|i| Polar::new(1.0 + i as f64 * 0.02, i as f64 * 0.01))
        .collect();
    let mut g = c.benchmark_group("quantizer");
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function("cell_of_polar", |b| {
        b.iter(|| {
            for p in &points {
                black_box(q.cell(black_box(*p)).ok());
            }
        })
    });
    let cells: Vec<Cell> = points.iter().filter_map(|p| q.cell(*p).ok()).collect();
    g.bench_function("value_of_cell", |b| {
        b.iter(|| {
            for c in &cells {
                black_box(q.value(black_box(*c)));
            }
        })
    });
    g.finish();
}

fn gossip(c: &mut Criterion) {
    let q = LogPolarQuantizer::new(1.25, 16).expect("valid quantizer");
    let w = Omega::new(0.6).expect("valid omega");
    let pairs: Vec<(Cell, Cell, Cell, Cell)> = (0..1024)
        .map(|i: i32| {
            (
                Cell::new(5 + i % 7, (i as u32 * 3) % 16),
                Cell::new(9 - i % 5, (i as u32 * 5) % 16),
                Cell::new(7, 8),
                Cell::new(7, (i as u32) % 16),
            )
        })
        .collect();
    let mut g = c.benchmark_group("gossip");
    g.throughput(Throughput::Elements(pairs.len() as u64));
    for update in [AngleUpdate::ShortestArc, AngleUpdate::Paper] {
        g.bench_function(format!("pair_cells/{update}"), |b| {
            b.iter(|| {
                for &(ci, cj, ti, tj) in &pairs {
                    black_box(gossip_pair(&q, w, update, ci, cj, ti, tj));
                }
            })
        });
    }
    let real: Vec<(Polar, Polar, Polar, Polar)> = pairs
        .iter()
        .map(|&(a, b, c, d)| (q.value(a), q.value(b), q.value(c), q.value(d)))
        .collect();
    g.bench_function("pair_real/shortest-arc", |b| {
        b.iter(|| {
            for &(yi, yj, ti, tj) in &real {
                black_box(gossip_pair_real(&q, w, AngleUpdate::ShortestArc, yi, yj, ti, tj).ok());
            }
        })
    });
    g.finish();
}

fn zsystem(c: &mut Criterion) {
    // A 32-follower chain, radial errors in ±3 and angular errors in ±3, both with sum 0.
    let radial: Vec<i64> = (0..32)
        .map(|i| [3, -1, 2, -3, 0, 1, -2, 0][i % 8])
        .collect();
    let angular: Vec<u32> = (0..32)
        .map(|i| [1, 15, 2, 14, 0, 3, 13, 0][i % 8])
        .collect();
    let sys = ZSystem::new(
        Omega::new(0.6).expect("valid omega"),
        AngleUpdate::ShortestArc,
        16,
    );
    let sim = Simulator::new(sys, &ZState { radial, angular }, u64::MAX).expect("valid state");
    let steps = (0..64).map(|s| sim.run_trial(s).1).sum::<u64>() / 64;
    let mut g = c.benchmark_group("zsystem");
    g.throughput(Throughput::Elements(steps.max(1)));
    let mut seed = 0u64;
    g.bench_function("trial_chain32", |b| {
        b.iter(|| {
            seed += 1;
            black_box(sim.run_trial(seed))
        })
    });
    g.finish();
}

criterion_group!(benches, quantizer, gossip, zsystem);
criterion_main!(benches);
