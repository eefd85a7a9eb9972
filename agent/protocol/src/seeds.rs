//! The seeds of a run's generators, derived from the scenario's seed so that a seeded run is
//! reproducible: one per round (carried by the round's commands) and one per agent and round
//! (its perception generator).

/// SplitMix64's finaliser: a bijective mixer of 64-bit values.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    mix(z)
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed carried by the commands of round `round` of a run seeded with `seed`.
pub fn round_seed(seed: u64, round: u64) -> u64 {
    mix(seed ^ round.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// The seed of agent `agent`'s perception generator in the round whose commands carry
/// `round_seed`.
pub fn perception_seed(round_seed: u64, agent: u32) -> u64 {
    splitmix64(round_seed ^ splitmix64(u64::from(agent).wrapping_add(0x5157_4152_4d21)))
}

/// The seed of agent `agent`'s camera-attitude generator in the round whose commands carry
/// `round_seed`: a stream of its own, so drawing attitudes changes no other draw of the run.
pub fn attitude_seed(round_seed: u64, agent: u32) -> u64 {
    splitmix64(round_seed ^ splitmix64(u64::from(agent).wrapping_add(0x7417_A771_7D00)))
}

/// The default seed of a run's wind (`vehicle.wind_seed`) when the scenario is seeded `seed`:
/// each drone's gusts mix in its index ([`controller::vehicle::wind_seed`]).
pub fn wind_seed(seed: u64) -> u64 {
    splitmix64(seed ^ 0x5717_AD00_5EED_0001)
}

/// The seed of follower `agent`'s Poisson clock in an `async` run seeded with `seed`: the
/// simulation's ([`controller::asynchronous::clock_seed`]), so a launched follower's clock
/// draws the same tick times as the simulated one.
pub fn clock_seed(seed: u64, agent: u32) -> u64 {
    controller::asynchronous::clock_seed(seed, agent)
}

/// The seed of the gossip whose [`GossipId::key`](crate::gossip::GossipId::key) is `key`
/// in an `async` run seeded with `seed`: it plays the part of a round's seed (each agent
/// mixes in its id for its perception and attitude generators).
pub fn gossip_seed(seed: u64, key: u64) -> u64 {
    round_seed(seed ^ 0xA57C_0000_0000_0001, key)
}

/// The seed of the capture delay agent `agent` draws for the gossip seeded `gossip_seed`,
/// `own` for its own capture, else for its successor's request.
pub fn capture_delay_seed(gossip_seed: u64, agent: u32, own: bool) -> u64 {
    // The purpose in the high half, the agent in the low one: an offset added to the id would
    // give agent `m`'s own capture and agent `m - 1`'s capture for `m` the same draw.
    let purpose: u64 = if own { 0xDE1A_0001 } else { 0xDE1A_0002 };
    splitmix64(gossip_seed ^ splitmix64((purpose << 32) | u64::from(agent)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_between_agents_and_rounds_and_repeat_for_the_same_inputs() {
        let a = perception_seed(round_seed(7, 1), 1);
        assert_ne!(a, perception_seed(round_seed(7, 1), 2));
        assert_ne!(a, perception_seed(round_seed(7, 2), 1));
        assert_eq!(a, perception_seed(round_seed(7, 1), 1));
        assert_ne!(a, attitude_seed(round_seed(7, 1), 1));
    }

    #[test]
    fn the_two_captures_of_every_estimate_draw_different_delays() {
        // Mover m's own capture and its predecessor's capture for it (agent m - 1).
        let g = gossip_seed(7, 5);
        let mut seen = std::collections::HashSet::new();
        for m in 1..64u32 {
            let own = capture_delay_seed(g, m, true);
            let pred = capture_delay_seed(g, m - 1, false);
            assert_ne!(own, pred, "mover {m}");
            assert!(seen.insert(own) && seen.insert(pred), "mover {m}");
        }
    }

    #[test]
    fn the_mixers_are_the_published_splitmix64() {
        // SplitMix64 with state 0: the first output of the reference generator.
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
        // The round seed is the finaliser without the increment (as recorded runs used it).
        assert_eq!(round_seed(0, 0), 0);
    }
}
