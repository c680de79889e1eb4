format: tree/1
doc: Teach one target.
params:
  code: {type: str, doc: the target's code}
  frames: {type: int, default: 5, doc: frames averaged}
root:
  teach_target: "teach[{code}]"
  params: {code: "{code}", frames: "{frames}"}
