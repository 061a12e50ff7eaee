"""Time under joint rate limits: the limits and their checks (:mod:`.limits`), the
time law (:mod:`.retime`, TOPP-RA) and the exports for robot stacks (:mod:`.export`)."""
