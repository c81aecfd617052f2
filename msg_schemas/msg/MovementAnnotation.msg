# Ground truth for one movement (carried in synthetic and annotated bags).

uint8 KIND_TRANSPORT=0
uint8 KIND_REACH=1
uint8 KIND_RETURN=2
uint8 KIND_OTHER=3

uint8 LABEL_NONE=0
uint8 LABEL_CAREFUL=1
uint8 LABEL_NOT_CAREFUL=2

# stamp: time the annotation was written (equal to end for synthetic sessions)
std_msgs/Header header

builtin_interfaces/Time start  # movement onset
builtin_interfaces/Time end    # movement offset
uint8 kind                     # KIND_*
uint8 label                    # LABEL_*; LABEL_NONE for movements without an object
string subject_id              # anonymous subject identifier
string scenario                # shelves, simple_table, advanced_table or a user-defined name
