format: tree/1
doc: Teach one target.
params:
  code: {type: str, doc: the target's code}
  frames: {type: int, default: 5, doc: frames averaged per mounting}
  mountings: {type: int, default: 4, doc: times the target is seated on the tool and measured (as teach.yaml)}
root:
  teach_target: "teach[{code}]"
  params: {code: "{code}", frames: "{frames}", mountings: "{mountings}"}
