# Simulated programmable DC supplies for the coils, in pyvisa-sim's definition format
# (spec 1.1): the default `--instruments` file of `amscr coils` and of the coil driver's
# `scpi` backend (`visa_library: ""`). Open it with
#   pyvisa.ResourceManager("config/instruments/bench_supply.yaml@sim")
#
# The dialect is the common INSTrument:NSELect family of multi-channel bench supplies
# (Keysight E36300 / N6700 and similar): a channel is selected, then programmed.
#   *IDN?  *RST  *CLS  OUTP:PROT:CLE
#   INST:NSEL <n> | INST:NSEL?            select output n (1..3)
#   CURR <A> | CURR? MAX | CURR? MIN      current setpoint (bipolar: -20.4..20.4 A)
#   VOLT <V> | VOLT? | VOLT? MAX          voltage compliance (0..40 V)
#   OUTP 0|1 | OUTP?                      output of the selected channel
#   MEAS:CURR?                            read-back of the output current
#   OUTP:PROT:WDOG 0|1 | OUTP:PROT:WDOG?  the I/O watchdog: outputs off after ...
#   OUTP:PROT:WDOG:DEL <s> | ...:DEL?     ... this long without SCPI traffic
#   SYST:ERR?                             the error queue: '+0,"No error"' when empty
# An unknown command or a value out of range queues '-100,"Command error"' and answers
# nothing (so an unknown query times out), as SCPI instruments do.
#
# What pyvisa-sim cannot do (docs/hardware.md): a property is a stored value, so
# MEAS:CURR? reads back the programmed current (also with the output off), and nothing
# changes with time (the watchdog is armed and read back, but never fires here; the
# simulated rig models it instead). Faults are injected by choosing a faulty resource
# below, by sending the instrument a command it does not know (it queues an error that
# the backend's next poll of SYST:ERR? finds), or by closing the VISA session under the
# backend (what a lost connection looks like to PyVISA).
#
# Resources:
#   TCPIP0::coil-supply.sim::inst0::INSTR          one three-channel supply: x, y, z
#   TCPIP0::coil-{x,y,z}.sim::inst0::INSTR         three one-channel supplies
#   TCPIP0::coil-supply-timeout.sim::inst0::INSTR  never answers MEAS:CURR? (time-out)
#   TCPIP0::coil-supply-protect.sim::inst0::INSTR  refuses OUTP 1 (-221, protection)
#   TCPIP0::coil-supply-10a.sim::inst0::INSTR      a +-10.2 A supply (below a 20 A limit)
#   TCPIP0::coil-supply-vcap.sim::inst0::INSTR     takes any VOLT but reads back 10 V (capped)
spec: "1.1"

_shared:
  eom: &eom
    TCPIP INSTR: {q: "\n", r: "\n"}
    USB INSTR: {q: "\n", r: "\n"}
    GPIB INSTR: {q: "\n", r: "\n"}
    ASRL INSTR: {q: "\n", r: "\n"}
  error: &error
    error_queue:
      - q: "SYST:ERR?"
        default: '+0,"No error"'
        command_error: '-100,"Command error"'
  dialogues: &dialogues
    - {q: "*IDN?", r: "AMSCR-SIM,BIPOLAR-3CH-20A,SIM0001,1.0"}
    - {q: "*RST"}
    - {q: "*CLS"}
    - {q: "OUTP:PROT:CLE"}
    - {q: "*OPC?", r: "1"}
  watchdog_enabled: &watchdog_enabled
    default: 0
    getter: {q: "OUTP:PROT:WDOG?", r: "{:d}"}
    setter: {q: "OUTP:PROT:WDOG {:d}"}
    specs: {type: int, valid: [0, 1]}
  watchdog_delay: &watchdog_delay
    default: 1.0
    getter: {q: "OUTP:PROT:WDOG:DEL?", r: "{:.6f}"}
    setter: {q: "OUTP:PROT:WDOG:DEL {:f}"}
    specs: {type: float, min: 0.001, max: 3600.0}
  channel_3: &selected_3
    default: "1"
    getter: {q: "INST:NSEL?", r: "{}"}
    setter: {q: "INST:NSEL {}"}
    specs: {type: str, valid: ["1", "2", "3"]}
  range_20a: &range_20a
    - {q: "CURR? MAX", r: "+2.040000E+01"}
    - {q: "CURR? MIN", r: "-2.040000E+01"}
    - {q: "VOLT? MAX", r: "+4.000000E+01"}
  current_20a: &current_20a
    default: 0.0
    getter: {q: "MEAS:CURR?", r: "{:+.6E}"}
    setter: {q: "CURR {:f}"}
    specs: {type: float, min: -20.4, max: 20.4}
  voltage: &voltage
    default: 0.0
    getter: {q: "VOLT?", r: "{:+.6E}"}
    setter: {q: "VOLT {:f}"}
    specs: {type: float, min: 0.0, max: 40.0}
  output: &output
    default: 0
    getter: {q: "OUTP?", r: "{:d}"}
    setter: {q: "OUTP {:d}"}
    specs: {type: int, valid: [0, 1]}

devices:
  bipolar_3ch:
    eom: *eom
    error: *error
    dialogues: *dialogues
    properties:
      selected_channel: *selected_3
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1", "2", "3"]
        can_select: "False"
        dialogues: *range_20a
        properties:
          current: *current_20a
          voltage: *voltage
          output: *output

  bipolar_1ch:
    eom: *eom
    error: *error
    dialogues:
      - {q: "*IDN?", r: "AMSCR-SIM,BIPOLAR-1CH-20A,SIM0002,1.0"}
      - {q: "*RST"}
      - {q: "*CLS"}
      - {q: "OUTP:PROT:CLE"}
      - {q: "*OPC?", r: "1"}
    properties:
      selected_channel:   # one output, always selected (the backend sends no INST:NSEL)
        default: "1"
        getter: {q: "INST:NSEL?", r: "{}"}
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1"]
        can_select: "False"
        dialogues: *range_20a
        properties:
          current: *current_20a
          voltage: *voltage
          output: *output

  bipolar_3ch_timeout:   # MEAS:CURR? is unknown: queued error, no answer, a time-out
    eom: *eom
    error: *error
    dialogues: *dialogues
    properties:
      selected_channel: *selected_3
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1", "2", "3"]
        can_select: "False"
        dialogues: *range_20a
        properties:
          current:
            default: 0.0
            setter: {q: "CURR {:f}"}
            specs: {type: float, min: -20.4, max: 20.4}
          voltage: *voltage
          output: *output

  bipolar_3ch_protect:   # the outputs are held off by a tripped protection
    eom: *eom
    error:
      error_queue:
        - q: "SYST:ERR?"
          default: '+0,"No error"'
          command_error: '-221,"Settings conflict;output protection tripped"'
    dialogues: *dialogues
    properties:
      selected_channel: *selected_3
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1", "2", "3"]
        can_select: "False"
        dialogues: *range_20a
        properties:
          current: *current_20a
          voltage: *voltage
          output:
            default: 0
            getter: {q: "OUTP?", r: "{:d}"}
            setter: {q: "OUTP {:d}"}
            specs: {type: int, valid: [0]}

  bipolar_3ch_10a:   # a smaller supply: cannot reach a 20 A limit, refused at open
    eom: *eom
    error: *error
    dialogues: *dialogues
    properties:
      selected_channel: *selected_3
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1", "2", "3"]
        can_select: "False"
        dialogues:
          - {q: "CURR? MAX", r: "+1.020000E+01"}
          - {q: "CURR? MIN", r: "-1.020000E+01"}
          - {q: "VOLT? MAX", r: "+4.000000E+01"}
        properties:
          current:
            default: 0.0
            getter: {q: "MEAS:CURR?", r: "{:+.6E}"}
            setter: {q: "CURR {:f}"}
            specs: {type: float, min: -10.2, max: 10.2}
          voltage: *voltage
          output: *output

  bipolar_3ch_vcap:   # the compliance does not take: VOLT? answers 10 V whatever was set
    eom: *eom
    error: *error
    dialogues: *dialogues
    properties:
      selected_channel: *selected_3
      watchdog_enabled: *watchdog_enabled
      watchdog_delay: *watchdog_delay
    channels:
      output:
        ids: ["1", "2", "3"]
        can_select: "False"
        dialogues:
          - {q: "CURR? MAX", r: "+2.040000E+01"}
          - {q: "CURR? MIN", r: "-2.040000E+01"}
          - {q: "VOLT? MAX", r: "+4.000000E+01"}
          - {q: "VOLT?", r: "+1.000000E+01"}
        properties:
          current: *current_20a
          voltage:
            default: 0.0
            setter: {q: "VOLT {:f}"}
            specs: {type: float, min: 0.0, max: 40.0}
          output: *output

resources:
  TCPIP0::coil-supply.sim::inst0::INSTR: {device: bipolar_3ch}
  TCPIP0::coil-x.sim::inst0::INSTR: {device: bipolar_1ch}
  TCPIP0::coil-y.sim::inst0::INSTR: {device: bipolar_1ch}
  TCPIP0::coil-z.sim::inst0::INSTR: {device: bipolar_1ch}
  TCPIP0::coil-supply-timeout.sim::inst0::INSTR: {device: bipolar_3ch_timeout}
  TCPIP0::coil-supply-protect.sim::inst0::INSTR: {device: bipolar_3ch_protect}
  TCPIP0::coil-supply-10a.sim::inst0::INSTR: {device: bipolar_3ch_10a}
  TCPIP0::coil-supply-vcap.sim::inst0::INSTR: {device: bipolar_3ch_vcap}
