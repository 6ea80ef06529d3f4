/// clusterspace firmware: one fixed base tick (100 Hz) drives several named rates through integer dividers.
///
/// Like crazyflie's RATE_DO_EXECUTE, but with an instance struct and countdowns instead of tick % divider, so a
/// wrapping tick counter never skews a rate. The port's main loop calls cs_scheduler_tick once per base period and
/// then runs each task whose cs_scheduler_due is true, passing it cs_scheduler_dt_s: the period comes from the
/// rate, never from scattered clock reads. Each rate must divide the base rate exactly. All rates are due on the
/// first tick. Nothing here blocks or allocates.
#ifndef CS_SCHEDULER_H
#define CS_SCHEDULER_H

#include "cs_common.h"
#include "cs_constants.h"

#define CS_SCHEDULER_MAX_RATES 8u
#define CS_SCHEDULER_STAGGER_TICKS 13u  ///< Phase step between the slots of cs_scheduler_stagger, base ticks.
#define CS_SCHEDULER_BASE_HZ CS_CONTROL_RATE_HZ  ///< The firmware's base tick (protocol/constants.toml).

/// The rates in Hz the firmware runs (the link module and the ports share them).
#define CS_RATE_CONTROL_HZ CS_CONTROL_RATE_HZ
#define CS_RATE_TELEMETRY_HZ 20u  ///< Its rate when added; cs_app sets it from TELEM_HZ (10 Hz by default).
#define CS_RATE_HEARTBEAT_HZ 1u

typedef struct {
    const char *name;      ///< Static string given to cs_scheduler_add (not copied).
    uint32_t divider;      ///< Base ticks per period.
    uint32_t countdown;    ///< Ticks until the next period starts.
    bool due;              ///< True for the tick that starts a period.
    uint32_t runs;         ///< Periods started so far (wraps).
} cs_scheduler_rate_t;

typedef struct {
    uint32_t base_hz;
    uint32_t ticks;        ///< Base ticks so far (wraps; informational).
    size_t count;
    cs_scheduler_rate_t rates[CS_SCHEDULER_MAX_RATES];
} cs_scheduler_t;

/// Starts an empty scheduler with base tick base_hz (> 0). Returns CS_OK or CS_ERR_ARGUMENT.
int cs_scheduler_init(cs_scheduler_t *sched, uint32_t base_hz);

/// Adds a rate of rate_hz named name (a string that outlives the scheduler). Returns its id (>= 0), CS_ERR_ARGUMENT
/// when a pointer is NULL, rate_hz is 0, above the base rate or does not divide it exactly, CS_ERR_STATE when the
/// name is already used, or CS_ERR_CAPACITY when CS_SCHEDULER_MAX_RATES rates exist.
int cs_scheduler_add(cs_scheduler_t *sched, const char *name, uint32_t rate_hz);

/// Changes rate id to one period every divider base ticks (1..base rate); the new period starts after the present
/// one ends. Returns CS_OK, or CS_ERR_ARGUMENT (nothing changed) for NULL, an unknown id or a divider out of range.
int cs_scheduler_set_divider(cs_scheduler_t *sched, int id, uint32_t divider);

/// Staggers rate id for node slot (e.g. a robot's system id - 1): its next period starts (slot *
/// CS_SCHEDULER_STAGGER_TICKS) mod divider base ticks from now instead of at once, so nodes that start together (a
/// cluster in HIL lockstep, or powered on at once) do not all send in the same tick. The step is coprime to the
/// dividers of 10 and 100 ticks, so consecutive slots get distinct phases. Call before the first tick, after the
/// divider is set. Returns CS_OK or CS_ERR_ARGUMENT (NULL, unknown id).
int cs_scheduler_stagger(cs_scheduler_t *sched, int id, uint32_t slot);

/// Returns the id of the rate called name, or CS_ERR_NOT_FOUND (also for NULL).
int cs_scheduler_find(const cs_scheduler_t *sched, const char *name);

/// Advances one base tick: marks the rates whose period starts now as due.
void cs_scheduler_tick(cs_scheduler_t *sched);

/// True when rate id starts a period on the present tick; false for an unknown id.
bool cs_scheduler_due(const cs_scheduler_t *sched, int id);

/// Period of rate id in seconds (1 / rate_hz), or 0 for an unknown id.
float cs_scheduler_dt_s(const cs_scheduler_t *sched, int id);

#endif
