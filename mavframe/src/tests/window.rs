//! The signing window on manual clocks: a restart, a replay to another receiver, frames stamped
//! ahead (refused, or accepted and locking their stream out for a bounded time) and behind.

use super::*;

/// 10 ms in signing units.
const MS10: u64 = S / 100;

#[test]
fn frames_captured_up_to_two_and_a_half_seconds_before_a_restart_are_refused_after_it() {
    let (mut rx, rx_clock) = verifying_at(NOW - 60 * S);
    let (mut op, op_clock) = signed_at(255, NOW - 5 * S / 2);
    // Captured 2.5, 2, 1.5, 1 and 0.5 s before the restart, each accepted then.
    let mut captured = Vec::new();
    for k in 0..5 {
        let t = NOW - 5 * S / 2 + k * S / 2;
        op_clock.set(t);
        rx_clock.set(t);
        let f = frame(&mut op, &pos());
        assert!(one(&mut rx, &f).is_ok(), "accepted before the restart");
        captured.push(f);
    }
    // Restarted at NOW: every one of them is refused, those within the past window too.
    let (mut restarted, restarted_clock) = verifying_at(NOW);
    restarted_clock.set(NOW + MS10);
    for f in &captured {
        assert_eq!(one(&mut restarted, f), Err(DropReason::Replay));
    }
    op_clock.set(NOW + MS10);
    assert!(one(&mut restarted, &frame(&mut op, &pos())).is_ok());
    // A sender lagging 0.3 s is accepted once its clock passes our start.
    let (mut slow, slow_clock) = signed_at(4, NOW - 3 * S / 10);
    assert_eq!(
        one(&mut restarted, &frame(&mut slow, &pos())),
        Err(DropReason::Replay)
    );
    slow_clock.set(NOW);
    restarted_clock.set(NOW + 3 * S / 10);
    assert!(one(&mut restarted, &frame(&mut slow, &pos())).is_ok());
}

#[test]
fn a_frame_replayed_to_a_receiver_that_never_heard_its_sender_is_refused() {
    // Two receivers up for a minute; the sender talks to the first only.
    let (mut first, first_clock) = verifying_at(NOW - 60 * S);
    first_clock.set(NOW);
    let (mut tx, _) = signed_at(250, NOW);
    let sent = frame(&mut tx, &pos());
    assert!(one(&mut first, &sent).is_ok());
    // Replayed to the second: within the past window it would pass (the bound on what a
    // window leaves open), beyond it it is refused.
    let (mut second, second_clock) = verifying_at(NOW - 60 * S);
    second_clock.set(NOW + PAST_TOLERANCE + 1);
    assert_eq!(one(&mut second, &sent), Err(DropReason::Replay));
    second_clock.set(NOW + 3 * S);
    assert_eq!(one(&mut second, &sent), Err(DropReason::Replay));
    let (mut third, third_clock) = verifying_at(NOW - 60 * S);
    third_clock.set(NOW + PAST_TOLERANCE);
    assert!(one(&mut third, &sent).is_ok(), "the edge of the window");
}

#[test]
fn a_known_stream_may_lag_our_clock_as_long_as_it_moves_forward() {
    let (mut rx, rx_clock) = verifying_at(NOW);
    let (mut tx, tx_clock) = signed_at(7, NOW);
    assert!(one(&mut rx, &frame(&mut tx, &pos())).is_ok());
    // Ten seconds on, the sender's clock is 8 s behind ours (a station stamping one unit per
    // frame): newer than its last frame, taken.
    rx_clock.set(NOW + 10 * S);
    tx_clock.set(NOW + 2 * S);
    let lagging = frame(&mut tx, &pos());
    assert!(one(&mut rx, &lagging).is_ok());
    // Its earlier frames stay refused, and so would the same frame at a receiver new to it.
    assert_eq!(one(&mut rx, &lagging), Err(DropReason::Replay));
    let (mut other, other_clock) = verifying_at(NOW);
    other_clock.set(NOW + 10 * S);
    assert_eq!(one(&mut other, &lagging), Err(DropReason::Replay));
}

#[test]
fn a_frame_too_far_ahead_is_refused_and_locks_nothing_out() {
    let (mut rx, _) = verifying_at(NOW);
    let (mut tx, _) = signed_at(250, NOW);
    assert!(one(&mut rx, &frame(&mut tx, &pos())).is_ok());
    for ahead in [FUTURE_TOLERANCE + 1, 10 * S, 86_400 * S] {
        let (mut fast, _) = signed_at(250, NOW + ahead);
        let future = frame(&mut fast, &pos());
        assert_eq!(one(&mut rx, &future), Err(DropReason::FutureTimestamp));
        // Nothing stored: the next frame in step with us is accepted at once.
        assert!(one(&mut rx, &frame(&mut tx, &pos())).is_ok(), "{ahead}");
        // Refused on a fresh receiver too, and a day on it is an ordinary frame.
        let (mut rx2, rx2_clock) = verifying_at(NOW);
        assert_eq!(one(&mut rx2, &future), Err(DropReason::FutureTimestamp));
        rx2_clock.set(NOW + ahead);
        assert!(one(&mut rx2, &future).is_ok());
    }
}

/// An accepted frame stamped `ahead` of our clock (at most the tolerance) makes its stream's
/// frames in step with us look like replays until our clock passes its stamp, and no longer:
/// walking both clocks in 10 ms steps, the first fresh frame accepted again comes at most
/// [`FUTURE_TOLERANCE`] (plus one step) after the stamped one.
#[test]
fn a_frame_stamped_ahead_locks_its_stream_out_for_at_most_the_tolerance() {
    for ahead in [1, MS10, S / 2, FUTURE_TOLERANCE - 1, FUTURE_TOLERANCE] {
        let (mut rx, rx_clock) = verifying_at(NOW);
        let (mut tx, tx_clock) = signed_at(250, NOW);
        assert!(one(&mut rx, &frame(&mut tx, &pos())).is_ok());
        let (mut ahead_tx, _) = signed_at(250, NOW + ahead);
        assert!(
            one(&mut rx, &frame(&mut ahead_tx, &pos())).is_ok(),
            "{ahead}"
        );
        let mut t = NOW;
        let accepted_again = loop {
            t += MS10;
            assert!(t <= NOW + 2 * FUTURE_TOLERANCE, "still locked out at {t}");
            rx_clock.set(t);
            tx_clock.set(t);
            match one(&mut rx, &frame(&mut tx, &pos())) {
                Ok(()) => break t,
                Err(r) => assert_eq!(r, DropReason::Replay),
            }
        };
        assert!(
            accepted_again > NOW + ahead,
            "{ahead}: not before the stamp"
        );
        assert!(
            accepted_again - NOW <= FUTURE_TOLERANCE + MS10,
            "{ahead}: locked out for {} units",
            accepted_again - NOW
        );
    }
}

#[test]
fn the_window_is_a_second_ahead_and_two_behind() {
    // The widths the module doc states, so a change to them is a change to this test too.
    assert_eq!(FUTURE_TOLERANCE, S);
    assert_eq!(PAST_TOLERANCE, 2 * S);
    let (mut rx, _) = verifying_at(NOW);
    let (mut edge, _) = signed_at(9, NOW + FUTURE_TOLERANCE);
    assert!(one(&mut rx, &frame(&mut edge, &pos())).is_ok());
    let (mut beyond, _) = signed_at(10, NOW + FUTURE_TOLERANCE + 1);
    assert_eq!(
        one(&mut rx, &frame(&mut beyond, &pos())),
        Err(DropReason::FutureTimestamp)
    );
}
