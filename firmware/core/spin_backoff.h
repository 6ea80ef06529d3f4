/// clusterspace: when a process waiting for its next lockstep message should spin and when it should sleep.
///
/// On a virtual machine a process that sleeps in poll() is woken through its CPU's idle state, which costs tens of
/// microseconds, several times a firmware step's work; polling for the message instead (yielding the CPU between
/// polls) avoids that while the CPUs are otherwise idle. On a contended CPU it is the other way round: a yield hands
/// the CPU to another process for a whole time slice (milliseconds) while a sleeper is run as soon as its message
/// comes. The waiter tells this module how each spin went; after CS_SPIN_BACKOFF_IN_A_ROW contended spins in a row
/// (one alone is noise: an idle machine shows a few a minute) it pauses spinning for a number of waits that starts at
/// CS_SPIN_BACKOFF_MIN_WAITS and doubles, up to CS_SPIN_BACKOFF_MAX_WAITS, each time the contention is found again
/// right after a pause; an uncontended spin resets it. Used by the host port (build/host/robot --spin-us) and by the
/// HIL's native lockstep core. Pure logic: no clock, no system calls.
#ifndef CS_SPIN_BACKOFF_H
#define CS_SPIN_BACKOFF_H

#include "cs_common.h"

/// A yield that gave the CPU away for longer than this found the CPU contended.
#define CS_SPIN_CONTENDED_YIELD_US 1000u
#define CS_SPIN_BACKOFF_IN_A_ROW 2u
#define CS_SPIN_BACKOFF_MIN_WAITS 200u
#define CS_SPIN_BACKOFF_MAX_WAITS 12800u

typedef struct {
    uint32_t pause_waits;     ///< Waits left that sleep at once.
    uint32_t next_pause;      ///< Length of the next pause, in waits.
    uint32_t contended_in_a_row;
} cs_spin_backoff_t;

/// Starts with spinning allowed and the shortest pause. Returns CS_OK, or CS_ERR_ARGUMENT for NULL.
int cs_spin_backoff_init(cs_spin_backoff_t *backoff);

/// Called at the start of each wait: true when it may spin, false when it should sleep at once (one wait of a
/// pause is then used up). False for NULL.
bool cs_spin_backoff_may_spin(cs_spin_backoff_t *backoff);

/// Reports how a wait that spun went: contended (a yield took longer than CS_SPIN_CONTENDED_YIELD_US) or not.
/// Starts a pause after CS_SPIN_BACKOFF_IN_A_ROW contended spins in a row. Does nothing for NULL.
void cs_spin_backoff_report(cs_spin_backoff_t *backoff, bool contended);

#endif
