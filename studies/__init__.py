"""Studies above the library: the paper's reproduction (:mod:`studies.reproduction`) and the
robustness of every law and the shipped policy to each realism factor
(:mod:`studies.robustness`). They use ``rrr3_gym``, ``controllers`` and ``agents``; nothing
in those imports them."""
