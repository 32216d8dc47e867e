"""Small BVH texts shared by the parser tests."""

MINIMAL_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0.0 0.0 0.0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0.0 10.0 0.0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0.0 5.0 0.0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0 0 0 0 0 0 0 0
1 2 3 4 5 6 7 8 9
"""

#: Joint names of :func:`arm_skeleton` by role (MotionBuilder/Mixamo style).
ARM_NAMES = {
    'hips': 'Hips', 'head': 'Head', 'left_shoulder': 'LeftArm', 'left_elbow': 'LeftForeArm',
    'left_wrist': 'LeftHand', 'left_finger_base': 'LeftHandMiddle1', 'right_shoulder': 'RightArm',
    'right_elbow': 'RightForeArm', 'right_wrist': 'RightHand',
    'right_finger_base': 'RightHandMiddle1',
}


def arm_skeleton(
    names: dict[str, str] | None = None,
    *,
    scale: float = 1.0,
    legs: bool = False,
    upper_arm: float = 28.0,
    forearm: float = 25.0,
    half_shoulders: float = 15.0,
    shoulder_height: float = 45.0,
    frames: int = 1,
    frame_time: str = '0.0333333',
    clavicles: tuple[str, str] | None = None,
) -> str:
    """A BVH of hips, head, two arms (and legs) in a T-pose, every channel zero.

    Lengths are in centimetres times ``scale`` (``scale=1/2.54`` writes inches); ``names``
    maps role -> joint name (default :data:`ARM_NAMES`); ``clavicles`` names a (left, right)
    joint at the shoulders' height, half way out, that each shoulder hangs from.
    """
    names = ARM_NAMES if names is None else names

    def v(x: float, y: float) -> str:
        return f'{x * scale:g} {y * scale:g} 0'

    def arm(side: str, sign: int) -> str:
        if clavicles is None:
            return shoulder(side, sign, v(sign * half_shoulders, shoulder_height))
        clavicle = clavicles[0] if side == 'left' else clavicles[1]
        return (f'  JOINT {clavicle}\n  {{\n'
                f'  OFFSET {v(sign * half_shoulders / 2, shoulder_height)}\n'
                '  CHANNELS 3 Zrotation Xrotation Yrotation\n'
                f'{shoulder(side, sign, v(sign * half_shoulders / 2, 0))}  }}\n')

    def shoulder(side: str, sign: int, offset: str) -> str:
        return f"""  JOINT {names[f'{side}_shoulder']}
  {{
    OFFSET {offset}
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {names[f'{side}_elbow']}
    {{
      OFFSET {v(sign * upper_arm, 0)}
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {names[f'{side}_wrist']}
      {{
        OFFSET {v(sign * forearm, 0)}
        CHANNELS 3 Zrotation Xrotation Yrotation
        JOINT {names[f'{side}_finger_base']}
        {{
          OFFSET {v(sign * 9, 0)}
          CHANNELS 3 Zrotation Xrotation Yrotation
          End Site
          {{
            OFFSET {v(sign * 3, 0)}
          }}
        }}
      }}
    }}
  }}
"""

    def leg(side: str, sign: int) -> str:
        prefix = side.capitalize()
        return f"""  JOINT {prefix}UpLeg
  {{
    OFFSET {v(sign * 9, -5)}
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT {prefix}Leg
    {{
      OFFSET {v(0, -42)}
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT {prefix}Foot
      {{
        OFFSET {v(0, -42)}
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {{
          OFFSET {v(0, -8)}
        }}
      }}
    }}
  }}
"""
    channels = 6 + 3 + 4 * 2 * 3 + (2 * 3 * 3 if legs else 0) + (2 * 3 if clavicles else 0)
    row = ' '.join(['0'] * channels)
    rows = '\n'.join([row] * frames)
    return f"""HIERARCHY
ROOT {names['hips']}
{{
  OFFSET {v(0, 95)}
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT {names['head']}
  {{
    OFFSET {v(0, 60)}
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {{
      OFFSET {v(0, 15)}
    }}
  }}
{arm('left', 1)}{arm('right', -1)}{leg('left', 1) + leg('right', -1) if legs else ''}}}
MOTION
Frames: {frames}
Frame Time: {frame_time}
{rows}
"""
