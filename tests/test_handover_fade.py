"""The blend's HFI term faded with the carrier (CtrlPars.emf_fade_hfi, handover.py): the
smaller carrier scales the HF signal in e_HFI by (1 − weight) but not the demodulator's noise,
so without the second factor that noise steers the estimate while the signal that holds it
fades. On the campaign's first 128 cases of table1, lowR and saturated (all error sources,
seed 0; the same cases both ways), the fade cuts the undetected lock losses by at least a
quarter, with at most half more cases with a true lock loss and at most 5 % more runaways.
Measured at cad31d6 (the first 128 rows per preset of docs/results/campaign/campaign.json
against without-fade/campaign.json): undetected 9 -> 1, cases with a true lock loss 26 -> 28,
runaways 108 -> 108; on all 2,500 cases 41 -> 10, 133 -> 143, 491 -> 488."""

from __future__ import annotations

from campaign_rows import count, first_rows, total

from pirlhfi.train import campaign

PRESETS = ["table1", "lowR", "saturated"]
N = 2 * campaign.CHUNK


def test_fading_the_hfi_term_cuts_undetected_lock_losses():
    on = first_rows(PRESETS, N, emf_fade_hfi=True)
    off = first_rows(PRESETS, N, emf_fade_hfi=False)
    und_on, und_off = total(on, "undetected"), total(off, "undetected")
    loss_on, loss_off = count(on, "true_lock_losses"), count(off, "true_lock_losses")
    assert und_on <= 0.75 * und_off, (und_on, und_off)
    assert loss_on <= 1.5 * loss_off, (loss_on, loss_off)
    assert count(on, "runaway") <= 1.05 * count(off, "runaway")
